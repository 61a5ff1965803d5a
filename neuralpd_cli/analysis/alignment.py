"""How the published tables were computed (reference.md, "Published numbers"): truncate every log to
t <= T, cut all to the shortest, and take every run's error against the reference run's x_ref,
sample by sample (the real runs were sampled at different instants)."""

import numpy as np


def paper_errors(logs: list[dict[str, np.ndarray]], reference: int, until: float) -> tuple[list[np.ndarray], np.ndarray]:
    """Errors (n, 3) of each log against logs[reference]'s x_ref, and the reference's times (n,).

    logs: dicts with t (N,), x (N, 3), x_ref (N, 3). n = the shortest count of samples with t <= until.
    """
    masks = [log["t"] <= until for log in logs]
    n = min(int(np.count_nonzero(m)) for m in masks)
    if n == 0:
        raise ValueError(f"a log has no sample at or before t = {until:g} s")
    x_ref = logs[reference]["x_ref"][masks[reference]][:n]
    errors = [x_ref - log["x"][m][:n] for log, m in zip(logs, masks)]
    return errors, logs[reference]["t"][masks[reference]][:n]
