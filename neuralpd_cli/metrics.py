"""Tracking-error measures per axis: pure functions of e (N, 3) m."""

import numpy as np

METRICS = ("rms", "mad", "medad", "max_abs", "iae", "mean", "settle_1mm")


def rms(e):
    return np.sqrt(np.mean(e**2, axis=0))


def mad(e):
    """Mean absolute deviation about the mean: the published tables' "MAD" (MATLAB's mad default)."""
    return np.mean(np.abs(e - np.mean(e, axis=0)), axis=0)


def medad(e):
    """Median absolute deviation about the median (what the paper's text names MAD)."""
    return np.median(np.abs(e - np.median(e, axis=0)), axis=0)


def max_abs(e):
    return np.max(np.abs(e), axis=0)


def iae(e, t):
    """Integral of |e| over time (m s): each sample holds for the time since the previous one
    (t_0 = 0), so irregularly sampled logs are weighted right."""
    return np.sum(np.abs(e) * np.diff(t, prepend=0.0)[:, None], axis=0)


def settling_time(e, t, band=1e-3):
    """Per axis, the time from which |e| stays below `band` to the end (s): t of the first sample
    after the last one outside the band; inf if the last sample is outside it."""
    out = np.empty(e.shape[1])
    for a in range(e.shape[1]):
        outside = np.flatnonzero(np.abs(e[:, a]) >= band)
        if len(outside) == 0:
            out[a] = t[0]
        elif outside[-1] == len(t) - 1:
            out[a] = np.inf
        else:
            out[a] = t[outside[-1] + 1]
    return out


def summarize(e: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]:
    """Every measure of METRICS, each (3,) for e_x, e_y, e_z, of errors e (N, 3) sampled at t (N,);
    NaN rows for an empty e."""
    if len(e) == 0:
        return {m: np.full(3, np.nan) for m in METRICS}
    return {"rms": rms(e), "mad": mad(e), "medad": medad(e), "max_abs": max_abs(e), "iae": iae(e, t),
            "mean": np.mean(e, axis=0), "settle_1mm": settling_time(e, t)}


def mean_and_std(summaries: list[dict[str, np.ndarray]]) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Per metric, the mean and the sample standard deviation (ddof 1; NaN for one run) over runs.
    settle_1mm is inf for a run that never settles, which makes its std NaN."""
    mean, std = {}, {}
    with np.errstate(invalid="ignore"):
        for metric in summaries[0]:
            values = np.array([s[metric] for s in summaries])
            mean[metric] = values.mean(axis=0)
            std[metric] = values.std(axis=0, ddof=1) if len(values) > 1 else np.full(values.shape[1], np.nan)
    return mean, std

