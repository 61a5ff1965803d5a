"""Point numba's on-disk cache at a folder named by a hash of this package's source.

numba invalidates a cached function only when its own file changes, not when a compiled function it
calls (in another file) does, so a stale cache could run old maths. Keying the folder on the source
of every compiled module makes any edit to them start from a fresh cache; NUMBA_CACHE_DIR set by the
user wins.
"""

import hashlib
import os
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]
# the folders with numba-compiled functions (the gym's steps call the kinematics' and the disturbances')
COMPILED = ("core", "robots", "controllers", "disturbances", "pipeline", "realrobot", "gym")


def source_hash() -> str:
    h = hashlib.sha256()
    for path in sorted(p for folder in COMPILED for p in (PACKAGE / folder).rglob("*.py")):
        h.update(str(path.relative_to(PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "neuralpd"
    folder = root / f"numba-{source_hash()}"
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    if "numba" in sys.modules:  # else numba reads the variable when it is imported (commands that need no
        import numba.core.config  # compiled code, like export, do not pay for importing it)

        numba.core.config.CACHE_DIR = str(folder)


def quiet_first_class_functions() -> None:
    """The registries' chains (literal_unroll over the kinds' compiled steps and hooks) are typed as
    numba's first-class functions, then inlined: no indirect call, and no warning worth showing."""
    import warnings

    from numba.core.errors import NumbaExperimentalFeatureWarning

    # numba wraps the text in terminal highlighting (ESC[1m...), and a filter's message matches from the start
    warnings.filterwarnings(
        "ignore",
        message=".*First-class function type feature is experimental",
        category=NumbaExperimentalFeatureWarning,
    )
