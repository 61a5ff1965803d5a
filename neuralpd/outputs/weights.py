"""weights.json written: a run's initial and final adaptive weights (what `init: {kind: run}` reads back
through rundir.read_weights)."""

from pathlib import Path

import numpy as np

from neuralpd.core import json_text
from neuralpd.rundir import WEIGHTS as WEIGHTS_FILE


def write_weights(directory: Path, controller: str, weights: np.ndarray, initial: np.ndarray) -> None:
    record = {
        "controller": controller,
        "axes": ["x", "y", "z"],
        "weights": weights.tolist(),
        "initial_weights": initial.tolist(),
    }
    (directory / WEIGHTS_FILE).write_text(json_text.dumps(record, indent=1) + "\n")  # a NaN weight: null
