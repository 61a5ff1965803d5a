"""The files `neuralpd identify` writes from an Identification (realrobot/identify.py): plant.yaml,
identification.csv, identification.md, controllers.csv and per_run.csv."""

from pathlib import Path

import numpy as np

from neuralpd.outputs.markdown_page import render
from neuralpd.realrobot.controller_fits import REPLAY_FROM
from neuralpd.realrobot.identify import (
    BASE_FRAME_MARGIN,
    BASE_FRAME_RESIDUAL,
    GAINS,
    WEIGHTS_WINDOW,
    Identification,
    actuator_draws,
    not_identifiable,
    plant_models,
)
from neuralpd.realrobot.plant import Plant, plant_yaml

UNITS = {"base_x": "m/s", "base_y": "m/s", "base_yaw": "rad/s"}


def _g(v) -> str:
    return "" if v is None or (isinstance(v, float) and np.isnan(v)) else repr(float(v))


def identification_rows(ident: Identification) -> list[list[str]]:
    """identification.csv: parameter, joint, value, unit, explained (on the runs fitted), held_out_explained,
    runs (those it came from, ; separated)."""
    fitted = ";".join(ident.fitted)
    rows = [["parameter", "joint", "value", "unit", "explained", "held_out_explained", "runs"]]
    for j in ident.joints:
        f, log_rate = j.plant_fit, j.fit
        note = fitted if f.excited else f"{fitted} (not commanded: not identified)"
        limit = f.limit if np.isfinite(f.limit) else None
        for parameter, value, unit in (
            ("delay", f.delay, "s"),
            ("tau", f.tau, "s"),
            ("gain", f.gain, ""),
            ("limit", limit, UNITS.get(j.joint, "rad/s")),
            ("delay_log_rate", log_rate.delay, "s"),
            ("tau_log_rate", log_rate.tau, "s"),
            ("gain_log_rate", log_rate.gain, ""),
            ("delay_continuous", j.continuous.delay if j.continuous else None, "s"),
            ("tau_continuous", j.continuous.tau if j.continuous else None, "s"),
            ("gain_continuous", j.continuous.gain if j.continuous else None, ""),
            ("delay_resolution", j.resolution, "s"),
            *_interval_rows(j),
        ):
            rows.append([parameter, j.joint, _g(value), unit, _g(f.explained), _g(j.held_out), note])
    fl_runs = ";".join(ident.rough)
    for fl in ident.floor:
        rows.append(["floor_std", fl.joint, _g(fl.std), UNITS[fl.joint], "", "", fl_runs])
        rows.append(["floor_tau", fl.joint, _g(fl.tau), "s", "", "", fl_runs])
        rows.append(["residual_std_rough", fl.joint, _g(fl.residual_rough), UNITS[fl.joint], "", "", fl_runs])
        rows.append(["residual_std_smooth", fl.joint, _g(fl.residual_smooth), UNITS[fl.joint], "", "", fitted])
    for joint, off, on in ident.load:
        rows.append(["gain_unloaded", joint, _g(off), "", "", "", fitted])
        rows.append(["gain_under_load", joint, _g(on), "", "", "", fitted])
    return rows


def _interval_rows(j) -> list[tuple[str, float | None, str]]:
    """identification.csv's 90 % intervals of a joint's plant delay, lag and gain (empty cells without them),
    the correlation of its delay and lag draws (near -1: they trade off along a valley), and how the
    two fits replayed held-out positions (continuous_adopted 1: the plant takes the continuous fit)."""
    iv = j.intervals
    delay = j.delay_interval or (None, None)
    tau, gain = (iv.tau, iv.gain) if iv else ((None, None), (None, None))
    c = j.choice
    unit = "m" if j.joint in ("base_x", "base_y") else "rad"
    return [
        ("delay_low", delay[0], "s"),
        ("delay_high", delay[1], "s"),
        ("tau_low", tau[0], "s"),
        ("tau_high", tau[1], "s"),
        ("gain_low", gain[0], ""),
        ("gain_high", gain[1], ""),
        ("delay_tau_correlation", iv.correlation if iv else None, ""),
        ("held_out_miss_log_rate", c.miss_log_rate if c else None, unit),
        ("held_out_miss_continuous", c.miss_continuous if c else None, unit),
        ("continuous_adopted", float(j.use_continuous), ""),
    ]


def controller_rows(ident: Identification) -> list[list[str]]:
    """controllers.csv: run, axis, kind, kp, ki, kd, explained (the contract), then dy_dyaw: the controllers'
    Jacobian error the command was recovered with (0: the published chain's Jacobian), and
    replay_explained: the share of the logged command the run's controller, replayed open loop on the
    logged errors (the PID with its recovered gains, the SNPD with the paper's settings), explains; the
    gains' 90 % intervals; not_identifiable: the gains this log cannot pin down (controller_fits.not_identifiable),
    whose cells are left empty; rate_hz: a PID's gains are per sample at this rate (the log's, or the loop's
    given by --loop-rate)."""
    lever = _g(ident.jacobian_lever or 0.0)
    rows = [
        [
            "run",
            "axis",
            "kind",
            "kp",
            "ki",
            "kd",
            "explained",
            "dy_dyaw",
            "replay_explained",
            "kp_low",
            "kp_high",
            "ki_low",
            "ki_high",
            "kd_low",
            "kd_high",
            "not_identifiable",
            "rate_hz",
        ]
    ]
    for c in ident.controllers:
        unknown = not_identifiable(c)  # left empty: a number the log cannot vouch for is not given
        gains = [None if name in unknown else getattr(c, name) for name in GAINS]
        rows.append(
            [
                c.run,
                c.axis,
                c.kind,
                *[_g(g) for g in gains],
                _g(c.explained),
                lever,
                _g(c.replay_explained),
                *[_g(v) for band in (c.intervals or ((None, None),) * 3) for v in band],
                " ".join(unknown),
                _g(c.rate_hz),
            ]
        )
    return rows


def _csv(rows: list[list[str]]) -> str:
    import csv
    import io

    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    return buf.getvalue()


def _rates(ident: Identification) -> str:
    rates = sorted({round(c.rate_hz, 3) for c in ident.controllers if c.kind == "pid" and np.isfinite(c.rate_hz)})
    return "per sample at " + ", ".join(f"{r:g} Hz" for r in rates) if rates else "no PID log"


def _joint_row(j) -> str:
    f = j.plant_fit
    if not f.excited:
        return f"| {j.joint} | - | - | - | - | - | - | not commanded | - |"
    held = "-" if j.held_out is None else f"{j.held_out:.3f}"
    cont = (
        f"{j.continuous.delay:.4f}, {j.continuous.tau:.4f}, {j.continuous.gain:.3f}{' *' if j.use_continuous else ''}"
        if j.continuous
        else "-"
    )
    return (
        f"| {j.joint} | {f.delay:.4f} | {f.tau:.4f} | {f.gain:.3f} | {_limit(f)} | {f.explained:.3f} | {held} | "
        f"{j.resolution:.4f} | {cont} |"
    )


def _limit(f) -> str:
    return f"{f.limit:.3f}" if np.isfinite(f.limit) else "none"


def _frame(ident: Identification) -> dict | None:
    if not ident.frame_explained:
        return None
    (wx, wy), (bx, by) = ident.frame_explained["world"], ident.frame_explained["base"]
    return {
        "chosen": "its own frame" if ident.base_frame else "the world frame",
        "adopted": ident.base_frame,
        **{k: f"{v:.3f}" for k, v in (("wx", wx), ("wy", wy), ("bx", bx), ("by", by))},
        "margin": f"{BASE_FRAME_MARGIN:g}",
        "residual": f"{BASE_FRAME_RESIDUAL:g}",
    }


def _floor_row(fl) -> str:
    smooth = "-" if fl.residual_smooth is None else f"{fl.residual_smooth:.3e}"
    return f"| {fl.joint} | {fl.std:.3e} {UNITS[fl.joint]} | {fl.tau:.4f} | {fl.residual_rough:.3e} | {smooth} |"


def _controller_row(c) -> str:
    ki = "-" if np.isnan(c.ki) else f"{c.ki:.6g}"
    replayed = "-" if np.isnan(c.replay_explained) else f"{c.replay_explained:.4f}"
    kp, kd = f"{c.kp:.6g}", f"{c.kd:.6g}"
    if c.intervals and np.all(np.isfinite(c.intervals)):
        (a, b), (c_lo, c_hi), (d, e) = c.intervals
        kp, ki, kd = kp + f" [{a:.4g}, {b:.4g}]", ki + f" [{c_lo:.4g}, {c_hi:.4g}]", kd + f" [{d:.4g}, {e:.4g}]"
    unknown = not_identifiable(c)
    kp, ki, kd = (
        f"not identifiable from this log ({text.split(' ', 1)[1]})" if name in unknown else text
        for name, text in zip(GAINS, (kp, ki, kd))
    )
    return f"| {c.run} | {c.axis} | {c.kind} | {kp} | {ki} | {kd} | {c.explained:.6f} | {replayed} |"


def _levers(ident: Identification) -> dict | None:
    if not ident.levers:
        return None
    kept = (
        f"kept: {ident.jacobian_lever:.8f} m (the plant gets the `jacobian_error` model)"
        if ident.jacobian_lever is not None
        else "not kept (they disagree, or it is 0)"
    )
    rows = [
        f"| {c.run} | {c.axis} | {c.kp:.6g} | {c.ki:.6g} | {c.kd:.6g} | {c.explained:.8f} |"
        for c in ident.uncorrected
        if c.axis == "y"
    ]
    return {"each": ", ".join(f"{name} {v:.8f} m" for name, v in ident.levers.items()), "kept": kept, "rows": rows}


def markdown(ident: Identification) -> str:
    """identification.md: the plant and the controllers, as tables, with where each number came from
    (outputs/templates/identification.md holds the text)."""
    return render(
        "identification.md",
        fitted=", ".join(ident.fitted),
        held_out=", ".join(ident.held_out) or "none",
        warnings=ident.warnings,
        joints=[_joint_row(j) for j in ident.joints],
        uncertainty=uncertainty_section(ident),
        frame=_frame(ident),
        floor=[_floor_row(fl) for fl in ident.floor],
        load=[f"| {j} | {off:.3f} | {on:.3f} |" for j, off, on in ident.load],
        per_run=[
            f"| {run} | {joint} | {f.delay:.4f} | {f.tau:.4f} | {f.gain:.3f} | {_limit(f)} | {f.explained:.3f} |"
            for run, joint, f in ident.per_run
            if f.excited
        ],
        adoption=list(ident.adoption.items()),
        rates=_rates(ident),
        weights_window=WEIGHTS_WINDOW,
        replay_from=f"{REPLAY_FROM:g}",
        controllers=[_controller_row(c) for c in ident.controllers],
        intervals=any(c.intervals for c in ident.controllers),
        levers=_levers(ident),
    )


def _band(band, digits: int = 4) -> str:
    return "-" if band is None or not np.all(np.isfinite(band)) else f"[{band[0]:.{digits}f}, {band[1]:.{digits}f}]"


def uncertainty_section(ident: Identification) -> list[str]:
    """identification.md's table of each joint's 90 % intervals and the fit it took, with why."""
    joints = [j for j in ident.joints if j.plant_fit.excited]
    if not any(j.intervals is not None or j.choice is not None for j in joints):
        return []
    several = len(ident.fitted) > 1
    out = [
        "",
        "### How well each parameter is known, and which fit the plant took",
        "",
        "*Explained* says how much of the measured velocity the model reproduces on these runs, not how well "
        "each number is known. The 90 % intervals say that: a block bootstrap, "
        + ("the runs drawn with replacement and within each drawn run its " if several else "the run's ")
        + "1 s blocks drawn with replacement, each draw refitted on a grid of delays and delay + lag "
        "(along the valley where the two trade off), the ends moved out by the delays that give the same "
        "run (a log period for the log-rate fit; for the continuous one, two of the loop's periods below, "
        "its hold) and the continuous model's own error.",
        "",
        "| joint | delay 90 % (s) | tau 90 % (s) | gain 90 % | delay-lag correlation | fit taken, and why |",
        "|---|---|---|---|---|---|",
    ]
    valleys = []
    for j in joints:
        iv = j.intervals
        r = "-" if iv is None or not np.isfinite(iv.correlation) else f"{iv.correlation:+.2f}"
        why = j.choice.why if j.choice is not None else "log-rate fit: no continuous-time fit to compare"
        out.append(
            f"| {j.joint} | {_band(j.delay_interval)} | {_band(iv.tau if iv else None)} | "
            f"{_band(iv.gain if iv else None, 3)} | {r} | {why} |"
        )
        if iv is not None and iv.valley:
            valleys.append(f"{j.joint} ({iv.correlation:+.2f})")
    if valleys:
        out += [
            "",
            f"Delay and lag trade off along a valley on {', '.join(valleys)}: a longer delay with a shorter lag "
            "fits about as well, so the draws move along it together and the pair (their sum, the response's "
            "centroid) is known better than either alone. plant.yaml's draws keep each draw's delay, lag and "
            "gain together.",
        ]
    return out


def fit_section(fit: str, closed, held_scores: dict | None = None, why: str = "") -> str:
    """identification.md's comparison of the open-loop and the closed-loop fit, and which plant.yaml holds."""
    from neuralpd.realrobot import closed_loop

    out = [
        "",
        "## Open-loop against closed-loop fit",
        "",
        f"plant.yaml holds the **{fit}-loop** fit{': ' + why if why else ''}.",
        "",
    ]
    if closed is None:
        return "\n".join(out) + "\n"
    out += [
        "The open-loop fit is the table above. The closed-loop fit starts from it and adds, one at a time, the "
        "model structures that bring the closed-loop simulations of the fitted runs (the controller that ran, "
        "the logged reference and times) closest to the logged tracking errors, each only where it improves "
        "the runs held out one at a time:",
        "",
        *closed_loop.report_lines(closed),
    ]
    if held_scores:
        out += [
            "",
            "On the `--hold-out` runs (closed-loop score, lower is better):",
            "",
            "| run | open-loop fit | closed-loop fit |",
            "|---|---|---|",
        ]
        out += [f"| {run} | {o:.3f} | {c:.3f} |" for run, (o, c) in held_scores.items()]
    return "\n".join(out) + "\n"


def write(
    directory: Path,
    ident: Identification,
    plant: Plant | None = None,
    draws: list[dict] | None = None,
    fit: str = "open",
    closed=None,
    held_scores: dict | None = None,
    why: str = "",
    misses: dict | None = None,
) -> None:
    """plant.yaml (the plant given, default the fitted one, and its draws), identification.csv,
    identification.md and controllers.csv into directory; with a closed-loop fit also closed_loop.csv
    and the two fits side by side in identification.md."""
    from neuralpd.realrobot import closed_loop

    plant = plant_models(ident) if plant is None else plant
    draws = actuator_draws(ident) if draws is None else draws
    header = (
        f"# neuralpd identify ({fit}-loop fit): fitted on {', '.join(ident.fitted)}; a spec takes this list "
        "as its disturbance:\n"
    )
    (directory / "plant.yaml").write_text(
        header + plant_yaml(plant, draws, ident.robot, misses, directory, ident.loop_rate)
    )
    (directory / "identification.csv").write_text(_csv(identification_rows(ident)))
    (directory / "identification.md").write_text(markdown(ident) + fit_section(fit, closed, held_scores, why))
    if closed is not None:
        closed_loop.write_csv(directory / "closed_loop.csv", closed)
    (directory / "controllers.csv").write_text(_csv(controller_rows(ident)))
    if ident.per_run:
        rows = [["run", "joint", "delay", "tau", "gain", "limit", "explained"]]
        rows += [
            [
                run,
                joint,
                _g(f.delay),
                _g(f.tau),
                _g(f.gain),
                _g(f.limit if np.isfinite(f.limit) else None),
                _g(f.explained),
            ]
            for run, joint, f in ident.per_run
            if f.excited
        ]
        (directory / "per_run.csv").write_text(_csv(rows))
