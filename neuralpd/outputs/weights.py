"""weights.json: a run's final adaptive weights, what `init: {kind: run}` reads back."""

import json
from pathlib import Path

import numpy as np

from neuralpd import json_text

WEIGHTS_FILE = "weights.json"


def write_weights(directory: Path, controller: str, weights: np.ndarray, initial: np.ndarray) -> None:
    record = {"controller": controller, "axes": ["x", "y", "z"], "weights": weights.tolist(),
              "initial_weights": initial.tolist()}
    (directory / WEIGHTS_FILE).write_text(json_text.dumps(record, indent=1) + "\n")  # a NaN weight: null


def read_weights(run_directory: str | Path) -> dict:
    """{"controller": kind, "weights": (3, n) array}; ValueError naming the file if unusable."""
    path = Path(run_directory) / WEIGHTS_FILE
    if not path.is_file():
        raise ValueError(f"no {WEIGHTS_FILE} in {run_directory} (is it the run directory of an adaptive controller?)")
    try:
        record = json.loads(path.read_text())
        weights = np.array(record["weights"], dtype=np.float64)
        controller = str(record["controller"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: unreadable weights ({exc})") from None
    if weights.ndim != 2 or weights.shape[0] != 3 or not np.all(np.isfinite(weights)):
        raise ValueError(f"{path}: weights must be 3 finite rows (x, y, z)")
    return {"controller": controller, "weights": weights}
