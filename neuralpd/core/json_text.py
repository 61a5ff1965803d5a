"""JSON that every parser reads: a NaN or an infinity (a run that diverged at its first step, weights
that blew up) is written as null, never as Python's bare NaN, which JSON.parse and other strict
parsers refuse."""

import json
import math


def _finite(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def dumps(value, indent: int | None = None) -> str:
    """json.dumps of value with every non-finite float as null (allow_nan=False: none is left)."""
    return json.dumps(_finite(value), indent=indent, allow_nan=False)
