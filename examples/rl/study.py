"""`make rl`: what learning adds to SNPD, asked fairly.

    python examples/rl/study.py --out runs/rl [--plant runs/rl/identified/plant.yaml] [--env-steps N]
        [--pid-ff runs/rl/tune-pid-ff/best.yaml]

Six methods on the rose under one plant (the identified real youBot's where --plant is given):
  PPO            a policy from scratch (u = its action);
  PPO + SNPD     a residual on SNPD (u = SNPD's u + its action), SNPD adapting as it runs;
  PPO + PID-ff   a residual on the PID with velocity feedforward;
  SNPD, PID-ff, PID (the paper's, no feedforward): no learning.
PID-ff's gains are the study's own (make rl tunes them on the rose under the same plant,
configs/tune/pid-ff-rl.yaml; --pid-ff gives the tune's best.yaml), for the baseline and the residual's base
alike; without --pid-ff they are the PID's defaults.
Each learned method is trained (examples/rl/train.py) on the rose for --training-seeds seeds, with the
memory observation (e, e_int, e_prev and the reference), observation statistics warmed up inside the
metrics window, an exploration noise stated in m/s, control every --frame-skip plant steps. Every policy
and baseline is then run with --eval-seeds evaluation seeds on the rose and on held-out trajectories
(circle, zsine, sinusoid) under the same plant.

The statistics are over training seeds: a learned method's value on a trajectory is, per training
seed, its RMS averaged over the evaluation seeds; its difference from SNPD is paired by evaluation
seed; the interval is Student's t over the training seeds. Writes OUT/report/report.md (the sentences
first), table.csv, training.png (return against env-steps, a line per training seed) and the runs.
"""

import argparse
import csv
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
TRAJECTORIES = ("rose", "circle", "zsine", "sinusoid")  # the first is the training one
LEARNED = {  # name -> (base controller, residual, u_max m/s, exploration m/s)
    "PPO": ({"kind": "pid"}, False, 0.25, 0.05),
    "PPO + SNPD": ({"kind": "snpd"}, True, 0.05, 0.01),
    "PPO + PID-ff": ({"kind": "pid", "feedforward": True}, True, 0.05, 0.01),
}
# what each learned method is measured against: a residual against its own base (what the learning adds to
# it), a policy from scratch against SNPD (whether learning replaces it)
AGAINST = {"PPO": "SNPD", "PPO + SNPD": "SNPD", "PPO + PID-ff": "PID-ff"}
BASELINES = {
    "SNPD": {"kind": "snpd"},
    "PID-ff": {"kind": "pid", "feedforward": True},
    "PID": {"kind": "pid"},
}
AXES = ("x", "y", "z")


def nanmean(values, axis=None):
    """np.nanmean, where a training seed whose every evaluation diverged is NaN without a warning: the
    report counts those seeds and says so."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(values, axis=axis)


def arguments(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--plant", help="a plant.yaml (neuralpd identify's): its disturbance is the plant")
    parser.add_argument("--env-steps", type=int, default=1_000_000, help="per training")
    parser.add_argument("--training-seeds", type=int, default=3)
    parser.add_argument("--eval-seeds", type=int, default=5)
    parser.add_argument("--frame-skip", type=int, default=10, help="plant steps an action is held for (1: 1 kHz)")
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument(
        "--pid-ff", help="a tune's best.yaml: its controller's kp, ki, kd are PID-ff's (the baseline and the base)"
    )
    args = parser.parse_args(argv)
    if args.training_seeds < 2 or args.eval_seeds < 1 or args.env_steps < 1 or args.frame_skip < 1:
        parser.error(
            "--training-seeds at least 2 (an interval over them), --eval-seeds, --env-steps, --frame-skip >= 1"
        )
    return args


def with_tuned_pid_ff(best: str | None) -> dict | None:
    """PID-ff's controller from a tune's best.yaml (its kp, ki, kd, feedforward on), set as the PID-ff
    baseline's and the PPO + PID-ff residual's base; None (the defaults kept) without one."""
    if best is None:
        return None
    controller = yaml.safe_load(Path(best).read_text()).get("controller") or {}
    if controller.get("kind") != "pid" or not all(k in controller for k in ("kp", "ki", "kd")):
        raise SystemExit(f"study.py: --pid-ff {best}: not a tuned PID's best.yaml (controller kind pid, kp, ki, kd)")
    tuned = {"kind": "pid", "feedforward": True, **{k: controller[k] for k in ("kp", "ki", "kd")}}  # per axis
    BASELINES["PID-ff"] = tuned
    base, residual, u_max, exploration = LEARNED["PPO + PID-ff"]
    LEARNED["PPO + PID-ff"] = (tuned, residual, u_max, exploration)
    return tuned


def slug(name: str) -> str:
    return name.lower().replace(" + ", "-").replace(" ", "-")


def spec_sets(plant: list, trajectory: str) -> list[str]:
    window = "metrics.window=[5, 60]"
    flow = yaml.safe_dump(plant, default_flow_style=True, width=10**6).strip()
    return [
        "--set",
        window,
        "--set",
        f"disturbance={flow}",
        "--set",
        f"trajectory={{kind: {trajectory}}}",
        "--set",
        "output.mcap=false",
    ]


DIVERGED = 3  # neuralpd run's exit code for a run that diverged: an answer, its outputs kept


def call(command: list[str], answers=(0,)) -> None:
    done = subprocess.run(command, cwd=ROOT)
    if done.returncode not in answers:
        raise SystemExit(f"study.py: {' '.join(command[:4])} ... exited {done.returncode}")


def train(out: Path, args, plant: list) -> dict:
    """Each learned method's policies: {name: [learned.yaml per training seed]}."""
    policies = {}
    for name, (base, residual, u_max, exploration) in LEARNED.items():
        policies[name] = []
        for seed in range(args.training_seeds):
            folder = out / "train" / f"{slug(name)}-{seed}"
            if not (folder / "learned.yaml").is_file():  # finished work is kept
                flow = yaml.safe_dump(base, default_flow_style=True).strip()
                call(
                    [
                        sys.executable,
                        "examples/rl/train.py",
                        "configs/rose.yaml",
                        *spec_sets(plant, "rose"),
                        "--set",
                        f"controller={flow}",
                        "--set",
                        f"name=rose-{slug(name)}",
                        "--out",
                        str(folder),
                        "--env-steps",
                        str(args.env_steps),
                        "--envs",
                        str(args.envs),
                        "--frame-skip",
                        str(args.frame_skip),
                        "--u-max",
                        str(u_max),
                        "--exploration",
                        str(exploration),
                        "--seed",
                        str(seed),
                        "--observation",
                        "memory",
                        "--norm-warm-up",
                        *(["--residual"] if residual else []),
                    ]
                )
            policies[name].append(folder / "learned.yaml")
    return policies


def evaluate(spec: str, sets: list[str], folder: Path, seeds: int) -> np.ndarray:
    """(seeds, 3) RMS of each evaluation seed, from the group's own summaries; NaN for a seed whose run
    diverged (run.json's status)."""
    if not (folder / "aggregate.csv").is_file():
        command = [sys.executable, "-m", "neuralpd", "run", spec, *sets, "--seeds", str(seeds), "--out", str(folder)]
        call(command, answers=(0, DIVERGED))
    rows = []
    for seed in range(seeds):
        run = folder / f"seed-{seed}"
        if json.loads((run / "run.json").read_text()).get("status") != "ok":
            rows.append([np.nan] * 3)
            continue
        with (run / "summary.csv").open() as f:
            rms = next(r for r in csv.DictReader(f) if r["metric"] == "rms")
        rows.append([float(rms[f"e_{a}"]) for a in AXES])
    return np.array(rows)


def t_interval(values: np.ndarray) -> tuple[float, float, float]:
    """Mean and 95 % Student's t interval of the finite values (NaN where fewer than 2)."""
    from scipy import stats

    values = values[np.isfinite(values)]
    n = len(values)
    if n < 2:
        mean = float(values[0]) if n else float("nan")
        return mean, float("nan"), float("nan")
    mean, half = float(np.mean(values)), float(stats.t.ppf(0.975, n - 1) * np.std(values, ddof=1) / np.sqrt(n))
    return mean, mean - half, mean + half


def norm(rms: np.ndarray) -> np.ndarray:
    """The error's 3D RMS from the per-axis ones: sqrt(x^2 + y^2 + z^2)."""
    return np.sqrt((rms**2).sum(axis=-1))


def main():
    args = arguments()
    out = Path(args.out)
    plant = yaml.safe_load(Path(args.plant).read_text())["disturbance"] if args.plant else []
    tuned = with_tuned_pid_ff(args.pid_ff)
    policies = train(out, args, plant)
    results = {}  # (method, trajectory) -> (training seeds or 1, eval seeds, 3)
    for trajectory in TRAJECTORIES:
        sets = spec_sets(plant, trajectory)
        for name, controller in BASELINES.items():
            flow = yaml.safe_dump(controller, default_flow_style=True).strip()
            folder = out / "eval" / trajectory / slug(name)
            results[name, trajectory] = evaluate(
                "configs/rose.yaml",
                [*sets, "--set", f"controller={flow}", "--set", f"name={trajectory}-{slug(name)}"],
                folder,
                args.eval_seeds,
            )[None]
        for name, learned in policies.items():
            results[name, trajectory] = np.stack(
                [
                    evaluate(
                        str(path),
                        [*sets, "--set", f"name={trajectory}-{slug(name)}-{i}"],
                        out / "eval" / trajectory / f"{slug(name)}-{i}",
                        args.eval_seeds,
                    )
                    for i, path in enumerate(learned)
                ]
            )
    report = out / "report"
    report.mkdir(parents=True, exist_ok=True)
    write_table(report / "table.csv", results)
    training_figure(report / "training.png", out, policies)
    speeds = {
        name: [json.loads((p.parent / "training.json").read_text())["env_steps_per_s"] for p in paths]
        for name, paths in policies.items()
    }
    (report / "report.md").write_text(markdown(results, args, bool(plant), speeds, tuned))
    print(f"the report is {report / 'report.md'}")


def write_table(path: Path, results: dict) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["method", "trajectory", "training_seeds", "rms_x", "rms_y", "rms_z", "rms_3d", "rms_3d_low", "rms_3d_high"]
        )
        for (name, trajectory), values in results.items():
            per_training = norm(nanmean(values, axis=1))  # each training seed's mean over the evaluation seeds
            mean = nanmean(values, axis=(0, 1))
            centre = float(nanmean(per_training))
            if len(per_training) > 1:
                _, low, high = t_interval(per_training)
            else:
                low = high = float(per_training[0])
            w.writerow(
                [
                    name,
                    trajectory,
                    len(per_training),
                    *(f"{v:.6g}" for v in mean),
                    f"{centre:.6g}",
                    f"{low:.6g}",
                    f"{high:.6g}",
                ]
            )


def training_figure(path: Path, out: Path, policies: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(policies), figsize=(4.2 * len(policies), 3.4), sharey=False)
    for ax, (name, paths) in zip(np.atleast_1d(axes), policies.items(), strict=True):
        for i, learned in enumerate(paths):
            rows = [r for r in csv.DictReader((learned.parent / "curve.csv").open()) if r["mean_reward_per_env_step"]]
            if rows:
                ax.plot(
                    [int(r["env_steps"]) for r in rows],
                    [float(r["mean_reward_per_env_step"]) for r in rows],
                    label=f"training seed {i}",
                    linewidth=1,
                )
        ax.set_title(name)
        ax.set_xlabel("env-steps")
        ax.set_ylabel("mean reward per env-step (rollout)")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(results: dict, args, identified: bool, speeds: dict, tuned: dict | None = None) -> str:
    plant = "the identified real-youBot plant" if identified else "the ideal plant (no YOUBOT_LOGS)"

    def gain(v) -> str:  # a gain per axis; the tune sets one for all three
        values = v if isinstance(v, list) else [v]
        return f"{values[0]:.4g}" if len(set(values)) == 1 else ", ".join(f"{x:.4g}" for x in values)

    gains = (
        f"PID-ff's gains are the study's own, tuned on the rose under the same plant (kp {gain(tuned['kp'])}, "
        f"ki {gain(tuned['ki'])}, kd {gain(tuned['kd'])}), for the baseline and the residual's base alike."
        if tuned
        else "PID-ff's gains are the PID's defaults (kp 1.5, ki 0.001, kd 0.5): not tuned for this plant."
    )
    lines = ["# What learning adds to SNPD", ""]
    lines += [
        f"PPO from scratch and PPO residuals on SNPD and on the PID with feedforward, trained on the rose under "
        f"{plant} ({args.training_seeds} training seeds, {args.env_steps:,} env-steps each, an action every "
        f"{args.frame_skip} plant steps), against SNPD, the PID with feedforward and the paper's PID; every "
        f"policy and controller run with {args.eval_seeds} evaluation seeds on the rose and on the held-out "
        "circle, zsine and sinusoid. RMS is over metrics.window [5, 60] s; 3D RMS is sqrt(x^2 + y^2 + z^2). "
        "Intervals are 95 % Student's t over the training seeds (each seed's mean over the evaluation "
        "seeds); the baselines have no training seeds. " + gains,
        "",
        "## The answers",
        "",
    ]
    said = [sentence(results, name, trajectory, AGAINST[name]) for name in LEARNED for trajectory in TRAJECTORIES]
    counts = {word: sum(f": {word}" in line for line in said) for word in ("better", "worse", "not distinguishable")}
    lines.append(
        f"In {len(said)} comparisons (each learned method against what it is measured against: a residual against "
        f"its own base, PPO from scratch against SNPD, on {len(TRAJECTORIES)} trajectories), learning is better in "
        f"{counts['better']}, worse in {counts['worse']} and not distinguishable in {counts['not distinguishable']}; "
        "the rest have too few finished training seeds for an interval."
    )
    lines.append("")
    lines += [f"- {line}" for line in said]
    lines += ["", "## RMS (mm)", ""]
    header = "| method | " + " | ".join(f"{t} x, y, z (3D [95 % interval])" for t in TRAJECTORIES) + " |"
    lines += [header, "|---|" + "---|" * len(TRAJECTORIES)]
    for name in (*LEARNED, *BASELINES):
        cells = []
        for trajectory in TRAJECTORIES:
            values = results[name, trajectory]
            mean = nanmean(values, axis=(0, 1)) * 1e3
            per_training = norm(nanmean(values, axis=1)) * 1e3
            interval = ""
            if len(per_training) > 1:
                _, low, high = t_interval(per_training)
                interval = f" [{low:.3g}, {high:.3g}]"
            centre = float(nanmean(per_training))
            cells.append(f"{mean[0]:.3g}, {mean[1]:.3g}, {mean[2]:.3g} ({centre:.3g}{interval})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## How it was trained",
        "",
        "- Observation: the memory observation (e, e_int, e_prev, q, t, x_ref, xdot_ref), normalized by "
        "VecNormalize with statistics warmed up on one episode of the plain controller inside the metrics "
        "window (not the 10 cm start-up), updated as training goes.",
        "- Actions: from scratch within +-0.25 m/s, its initial exploration noise 0.05 m/s; residuals within "
        "+-0.05 m/s, noise 0.01 m/s (the rose's peak reference speed is about 0.04 m/s).",
        "- Reward: -(1e4 . e^2) per plant step, summed over the frame skip.",
        f"- Control every {args.frame_skip} plant steps; the base controllers of the residuals at every step "
        "(1 kHz). `--frame-skip 1` trains at 1 kHz: ten times the env-steps for the same simulated time.",
        "- Speed here (env-steps/s, per training seed): "
        + "; ".join(f"{name} {', '.join(f'{v:,}' for v in values)}" for name, values in speeds.items())
        + ".",
        "- Training with torch is not guaranteed bit-reproducible (across machines and thread counts); each "
        "saved policy's evaluation is.",
        "",
        "![training](training.png)",
        "",
    ]
    return "\n".join(lines)


def sentence(results: dict, name: str, trajectory: str, against: str = "SNPD") -> str:
    """What a learned method adds to a baseline (its residual's base, or SNPD) on one trajectory, over
    training seeds, with SNPD's value beside it."""
    learned, snpd = results[name, trajectory], results[against, trajectory][0]
    held = "" if trajectory == "rose" else " (held out)"
    diverged = int(np.isnan(learned[..., 0]).sum())
    runs = learned.shape[0] * learned.shape[1]
    if diverged == runs:
        return f"{name} on the {trajectory}{held}: every run diverged ({runs} of {runs})."
    per_training = norm(nanmean(learned, axis=1)) * 1e3
    base = float(norm(nanmean(snpd, axis=0)) * 1e3)
    own_snpd = float(norm(nanmean(results["SNPD", trajectory][0], axis=0)) * 1e3)
    beside = "" if against == "SNPD" else f" (SNPD's: {own_snpd:.3g} mm)"
    difference = nanmean(norm(learned) - norm(snpd)[None], axis=1) * 1e3  # paired by evaluation seed
    mean, low, high = t_interval(difference)
    better = int((difference < 0).sum())
    if not np.isfinite(low):
        verdict = "too few training seeds finished for an interval"
    elif high < 0:
        verdict = f"better than {against}"
    elif low > 0:
        verdict = f"worse than {against}"
    else:
        verdict = f"not distinguishable from {against}"
    left_out = f"; {diverged} of its {runs} runs diverged and are left out" if diverged else ""
    return (
        f"{name} on the {trajectory}{held}: 3D RMS {nanmean(per_training):.3g} mm "
        f"against {against}'s {base:.3g} mm, "
        f"a difference of {mean:+.3g} mm [95 % interval {low:+.3g}, {high:+.3g}] over "
        f"{int(np.isfinite(difference).sum())} training seeds, {better} of which are below {against}: "
        f"{verdict}{left_out}{beside}."
    )


if __name__ == "__main__":
    main()
