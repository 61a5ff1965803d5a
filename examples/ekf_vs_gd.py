"""EKF against plain gradient descent on the same networks: RMS and the time from which |e| stays
under 1 mm, over seeds, for circle and rose on the published chain. Prints a Markdown table.

    .venv/bin/python examples/ekf_vs_gd.py [--seeds 10]
"""

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from neuralpd import metrics
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.spec.load import validate_spec

TRAINERS = {  # label -> controller fields
    "snpd": [
        ("EKF", {}),
        ("GD lr=10", {"trainer": "gd", "lr": 10}),
        ("GD lr=100", {"trainer": "gd", "lr": 100}),
        ("GD lr=1000", {"trainer": "gd", "lr": 1000}),
    ],
    "mnpd": [
        ("EKF", {}),
        ("GD lr=0.3", {"trainer": "gd", "lr": 0.3}),
        ("GD lr=1", {"trainer": "gd", "lr": 1}),
        ("GD lr=3", {"trainer": "gd", "lr": 3}),
    ],
}


def one(args):
    trajectory, kind, fields, seed = args
    spec = validate_spec(
        {
            "seed": seed,
            "robot": {"chain": "published"},
            "trajectory": {"kind": trajectory},
            "controller": {"kind": kind, **fields},
        },
        "study",
    )
    trace = simulate_spec(spec)
    if trace.status != "ok":
        return None
    s = metrics.summarize(trace.e, trace.t)
    return s["rms"], s["settle_1mm"]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=10)
    n = parser.parse_args().seeds
    print(
        "| trajectory | controller | trainer | diverged | RMS e_x | RMS e_y | RMS e_z "
        "| settle x (s) | settle y (s) | settle z (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    with ProcessPoolExecutor(len(os.sched_getaffinity(0))) as pool:
        for trajectory in ("circle", "rose"):
            for kind, variants in TRAINERS.items():
                for label, fields in variants:
                    results = list(pool.map(one, [(trajectory, kind, fields, s) for s in range(n)]))
                    ok = [r for r in results if r is not None]
                    cells = []
                    if ok:
                        rms = np.array([r[0] for r in ok])
                        settle = np.array([r[1] for r in ok])
                        cells += [f"{m:.3e} ± {s:.1e}" for m, s in zip(rms.mean(0), rms.std(0, ddof=1))]
                        cells += [f"{np.median(v):.2f}" for v in settle.T]  # median: inf-safe
                    else:
                        cells = ["-"] * 6
                    print(
                        f"| {trajectory} | {kind.upper()} | {label} | {n - len(ok)}/{n} | " + " | ".join(cells) + " |"
                    )


if __name__ == "__main__":
    main()
