"""What sweep and tune files share: the keys every study file has (name, base, set, seeds, objective),
loading one with its base spec, merging a variant into a spec's data, the seeds of a point, and the
error both raise."""

import copy
from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError, field_validator

from neuralpd import metrics
from neuralpd.errors import NeuralpdError
from neuralpd.params.types import Strict
from neuralpd.spec.load import read_yaml

NAME = r"^[A-Za-z0-9_-][A-Za-z0-9_.-]*$"  # a study's or variant's name: a path-safe folder name (no . or ..)
MAX_SEEDS = 10_000  # seeds of one point or trial
MAX_RUNS = 1_000_000  # runs of one study: points x seeds, or trials x seeds


class StudyError(NeuralpdError):
    """A sweep or tune file that cannot run; .lines holds one line per problem."""


class StudyFile(Strict):
    """The keys of every study file."""

    name: str = Field(min_length=1, max_length=100, pattern=NAME)
    base: str | dict = Field(description="a spec file (relative to the study file) or an inline mapping")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted keys set at every point")
    seeds: int | list[int] = Field(
        1,
        description=f"a count (seed .. seed + n - 1 of each point's spec), 1 to "
        f"{MAX_SEEDS}, or a list of distinct seeds >= 0",
    )
    objective: str = Field("mean(rms)", description="what ranks the points: rms.e_y, mean(rms), max(mad), ...")

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v):
        if isinstance(v, int) and not 1 <= v <= MAX_SEEDS:
            raise ValueError(f"a count of seeds from 1 to {MAX_SEEDS}")
        if isinstance(v, list) and (not v or len(set(v)) != len(v) or min(v) < 0 or len(v) > MAX_SEEDS):
            raise ValueError(f"a list of 1 to {MAX_SEEDS} distinct seeds >= 0")
        return v

    @field_validator("set")
    @classmethod
    def _dotted(cls, v):
        return dotted_keys(v)

    @field_validator("objective")
    @classmethod
    def _objective(cls, v):
        metrics.parse_objective(v)
        return v

    def seeds_of(self, spec_seed: int) -> list[int]:
        """The seeds a point whose spec has seed `spec_seed` runs: the count from it, or the list."""
        return list(range(spec_seed, spec_seed + self.seeds)) if isinstance(self.seeds, int) else list(self.seeds)

    @property
    def seed_count(self) -> int:
        return self.seeds if isinstance(self.seeds, int) else len(self.seeds)


def dotted_keys(v: dict) -> dict:
    for key in v:
        if not key or any(not part for part in key.split(".")):
            raise ValueError(f"{key!r}: expected a dotted key such as controller.ekf.q")
    return v


def _message(err) -> str:
    msg = err["msg"].removeprefix("Value error, ")
    return "unknown key" if err["type"] == "extra_forbidden" else msg


def _where(loc: tuple) -> str:
    """A validation error's dotted place, without the tags pydantic puts in for a union's member
    (space.kp.range.low -> space.kp.low)."""
    parts = [str(p) for i, p in enumerate(loc) if not (i and loc[0] == "space" and p in ("range", "choices"))]
    return ".".join(parts)


def load_study_file(path: Path, model, what: str):
    """A sweep or tune file validated by `model`, the base spec's data and the folder its relative
    paths start from; StudyError with one line per problem."""
    path = Path(path)
    try:
        data = read_yaml(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise StudyError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    except UnicodeDecodeError:
        raise StudyError([f"{path}: not UTF-8 text"]) from None
    except yaml.YAMLError as exc:
        raise StudyError([f"{path}: yaml: {getattr(exc, 'problem', None) or exc}"]) from None
    if not isinstance(data, dict):
        raise StudyError([f"{path}: {what}: the top level must be a mapping of keys to values"])
    try:
        study = model.model_validate(data)
    except ValidationError as exc:
        raise StudyError([f"{path}: {_where(e['loc']) or what}: {_message(e)}" for e in exc.errors()]) from None
    if isinstance(study.base, str):
        base_path = (path.parent / study.base).resolve()
        try:
            base = read_yaml(base_path.read_bytes().decode("utf-8")) or {}
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise StudyError(
                [f"{path}: base: cannot read {base_path} ({getattr(exc, 'strerror', None) or exc})"]
            ) from None
        if not isinstance(base, dict):
            raise StudyError([f"{path}: base: {base_path} is not a mapping of keys to values"])
        return study, base, base_path.parent
    return study, copy.deepcopy(study.base), path.parent


def merge(base: dict, variant: dict) -> dict:
    """variant merged into base key by key (mappings recursively, lists and values replaced whole); a
    variant that sets controller.kind replaces the whole controller, since kinds share no keys."""
    out = copy.deepcopy(base)
    for key, value in variant.items():
        if key == "controller" and isinstance(value, dict) and "kind" in value:
            out[key] = copy.deepcopy(value)
        elif isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out
