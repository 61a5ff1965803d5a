"""neuralpd tune: Optuna over spec values with SQLite storage, pruning part-way, best.yaml that
reproduces the best objective, resumption, both engines, clean refusals."""

import csv
import json
import sqlite3

import numpy as np
import pytest
from typer.testing import CliRunner

from neuralpd import metrics, rundir
from neuralpd.analysis import groups
from neuralpd.cli import app

BASE = "name: base\nduration: 3\nrobot: {chain: published}\ntrajectory: {kind: circle}\ncontroller: {kind: snpd}\n"
TUNE = """\
name: small-tune
base: base.yaml
seeds: 2
objective: mean(rms)
space:
  controller.ekf.q: {low: 1.0e-3, high: 1.0, log: true}
  controller.ekf.eta: {low: 0.05, high: 0.8}
sampler: {kind: tpe, seed: 3}
pruner: {kind: median, every: 1.0}
"""


def write(tmp_path, text=TUNE):
    (tmp_path / "base.yaml").write_text(BASE)
    (tmp_path / "tune.yaml").write_text(text)
    return tmp_path / "tune.yaml"


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    root = tmp_path_factory.mktemp("tune")
    result = CliRunner().invoke(app, ["tune", str(write(root)), "--trials", "8", "--out", str(root / "out")])
    assert result.exit_code == 0, result.output
    (root / "first-report.html").write_bytes(
        (root / "out" / "report.html").read_bytes()
    )  # later tests resume the study
    return root


@pytest.mark.expensive
def test_outputs_and_storage(tuned):
    out = tuned / "out"
    assert {p.name for p in out.iterdir()} >= {"study.db", "trials.csv", "best.yaml", "history.svg", "report.html"}
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert (
        len(rows) == 8
        and {r["state"] for r in rows} <= {"complete", "pruned"}
        and "complete" in {r["state"] for r in rows}
    )
    assert list(rows[0])[:5] == ["number", "state", "objective", "controller.ekf.q", "controller.ekf.eta"]
    with sqlite3.connect(out / "study.db") as db:  # a real database, as optuna-dashboard opens it
        assert db.execute("select count(*) from trials").fetchone()[0] == 8


@pytest.mark.expensive
def test_best_yaml_reproduces_the_best_objective(tuned, tmp_path):
    rows = [r for r in csv.DictReader(open(tuned / "out" / "trials.csv")) if r["state"] == "complete"]
    best = min(float(r["objective"]) for r in rows)
    result = CliRunner().invoke(
        app,
        [
            "run",
            str(tuned / "out" / "best.yaml"),
            "--seeds",
            "0,1",
            "--set",
            "output.mcap=false",
            "--out",
            str(tmp_path / "best"),
        ],
    )
    assert result.exit_code == 0, result.output
    objective = metrics.parse_objective("mean(rms)")
    values = [objective(rundir.read_summary(tmp_path / "best" / f"seed-{s}" / "summary.csv")) for s in (0, 1)]
    assert float(np.mean(values)) == pytest.approx(best, rel=1e-12)


@pytest.mark.expensive
def test_resume_continues_the_study(tuned):
    result = CliRunner().invoke(
        app,
        [
            "tune",
            str(tuned / "tune.yaml"),
            "--trials",
            "2",
            "--confirm",
            "0",
            "--out",
            str(tuned / "out"),
            "--resume",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "8 trials already in" in result.stderr and "10 trials" in result.stderr
    assert len(list(csv.DictReader(open(tuned / "out" / "trials.csv")))) == 10


@pytest.mark.expensive
def test_dask_engine(tmp_path):
    result = CliRunner().invoke(
        app,
        [
            "tune",
            "--no-figures",
            str(write(tmp_path)),
            "--trials",
            "2",
            "--confirm",
            "0",
            "--engine",
            "dask",
            "--workers",
            "2",
            "--out",
            str(tmp_path / "out"),
        ],
    )
    assert result.exit_code == 0, result.output
    assert len(list(csv.DictReader(open(tmp_path / "out" / "trials.csv")))) == 2


BAD = {
    "low above high": (
        TUNE.replace("{low: 0.05, high: 0.8}", "{low: 0.8, high: 0.05}"),
        "space.controller.ekf.eta: low (0.8) must be below high (0.05)",
    ),
    "log range from 0": (
        TUNE.replace("{low: 0.05, high: 0.8}", "{low: 0, high: 0.8, log: true}"),
        "space.controller.ekf.eta: a log range needs low > 0",
    ),
    "NaN bound": (
        TUNE.replace("{low: 0.05, high: 0.8}", "{low: .nan, high: 0.8}"),
        "space.controller.ekf.eta.low: Input should be a finite number",
    ),
    "infinite bound": (
        TUNE.replace("{low: 0.05, high: 0.8}", "{low: 0.05, high: .inf}"),
        "space.controller.ekf.eta.high: Input should be a finite number",
    ),
    "int range without an integer": (
        TUNE.replace("{low: 0.05, high: 0.8}", "{low: 0.05, high: 0.8, int: true}"),
        "no integer lies in [0.05, 0.8]",
    ),
    "grid over a continuous range": (
        TUNE.replace("sampler: {kind: tpe, seed: 3}", "sampler: {kind: grid}"),
        "needs a step (or int: true)",
    ),
    "no seeds": (TUNE.replace("seeds: 2", "seeds: 0"), "seeds: a count of seeds from 1 to 10000"),
    "negative seeds": (TUNE.replace("seeds: 2", "seeds: -3"), "seeds: a count of seeds from 1 to 10000"),
    "too many seeds": (TUNE.replace("seeds: 2", "seeds: 10001"), "seeds: a count of seeds from 1 to 10000"),
    "no metric": (TUNE.replace("mean(rms)", "mean(speed)"), "names no metric"),
    "key not in the spec": (
        TUNE.replace("controller.ekf.eta", "controller.ekf.zeta"),
        "controller.ekf.zeta: unknown key",
    ),
    "unknown key": (TUNE + "colour: red\n", "colour: unknown key"),
    "value the spec refuses": (
        TUNE.replace("{low: 0.05, high: 0.8}", "{low: -1, high: 0.8}"),
        "controller.ekf.eta: Input should be greater than 0",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_tuning_files(tmp_path, case):
    text, message = BAD[case]
    path = write(tmp_path, text)
    result = CliRunner().invoke(
        app, ["tune", "--no-figures", str(path), "--trials", "2", "--confirm", "0", "--out", str(tmp_path / "out")]
    )
    assert result.exit_code == 2, result.output
    assert any(message in line for line in result.stderr.splitlines()), result.stderr
    assert all(line.startswith(f"{path}: ") for line in result.stderr.strip().splitlines())
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr  # one problem, one line
    assert not (tmp_path / "out").exists() and "Traceback" not in result.output


@pytest.mark.expensive
def test_grid_sampler_visits_every_combination_once(tmp_path):
    text = (
        "name: grid\nbase: base.yaml\nset: {duration: 0.2, controller.kind: pid}\nobjective: mean(rms)\n"
        "space:\n  controller.kp: {choices: [1.0, 2.0]}\n  controller.kd: {low: 0.25, high: 0.75, step: 0.25}\n"
        "sampler: {kind: grid}\n"
    )
    path = write(tmp_path, text)
    result = CliRunner().invoke(
        app,
        [
            "tune",
            "--no-figures",
            str(path),
            "--trials",
            "6",
            "--confirm",
            "0",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "out"),
        ],
    )
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader(open(tmp_path / "out" / "trials.csv")))
    visited = sorted((float(r["controller.kp"]), float(r["controller.kd"])) for r in rows)
    assert visited == [(kp, kd) for kp in (1.0, 2.0) for kd in (0.25, 0.5, 0.75)]
    assert all(r["state"] == "complete" for r in rows)


@pytest.mark.expensive
def test_best_yaml_header_command_runs_for_a_one_seed_study(tmp_path):
    from neuralpd.studies.tune import reproduce_command

    assert reproduce_command(0, [0]) == "neuralpd run best.yaml"
    assert reproduce_command(4, [4, 5, 6]) == "neuralpd run best.yaml --seeds 3"
    assert reproduce_command(0, [3, 7]) == "neuralpd run best.yaml --seeds 3,7"
    text = (
        TUNE.replace("seeds: 2", "seeds: [5]").replace("pruner: {kind: median, every: 1.0}\n", "")
        + "set: {duration: 0.3}\n"
    )
    path = write(tmp_path, text)
    result = CliRunner().invoke(
        app,
        [
            "tune",
            "--no-figures",
            str(path),
            "--trials",
            "2",
            "--confirm",
            "0",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "out"),
        ],
    )
    assert result.exit_code == 0, result.output
    best = tmp_path / "out" / "best.yaml"
    header = best.read_text().splitlines()[1]
    assert "`neuralpd run best.yaml`" in header, header
    claimed = float(best.read_text().split(" = ")[1].split(",")[0])
    run = CliRunner().invoke(app, ["run", str(best), "--out", str(tmp_path / "again")])
    assert run.exit_code == 0, run.output
    from neuralpd.rundir import read_summary

    assert np.mean(read_summary(tmp_path / "again" / "summary.csv")["rms"]) == pytest.approx(claimed, rel=1e-6)


@pytest.mark.expensive
def test_the_best_trial_is_confirmed_on_fresh_seeds(tuned):
    """--confirm 20 (the default): the best trial and the base spec on seeds the study never used, paired;
    confirmation.csv's objective row is the mean over those runs' own summaries."""
    out = tuned / "out"
    rows = list(csv.DictReader(open(out / "confirmation.csv")))
    head = rows[0]
    assert list(head)[:18] == [
        "group_a",
        "group_b",
        "metric",
        "axis",
        "paired",
        "n",
        "mean_a",
        "mean_b",
        "diff",
        "diff_low",
        "diff_high",
        "ratio",
        "p_wilcoxon",
        "p_t",
        "p_holm",
        "effect",
        "effect_kind",
        "significant",
    ]  # the contract's columns first, then the ones added since (test, family, ...)
    assert list(head) == groups.STATS_COLUMNS
    assert (head["group_a"], head["group_b"], head["metric"], head["paired"], head["n"]) == (
        "base",
        "best",
        "objective",
        "true",
        "20",
    )
    seeds = json.loads((out / "confirmation" / "best" / "seeds.json").read_text())["seeds"]
    assert seeds == list(range(2, 22))  # the study's seeds were 0 and 1
    objective = metrics.parse_objective("mean(rms)")
    for group, column in (("best", "mean_b"), ("base", "mean_a")):
        values = [
            objective(rundir.read_summary(out / "confirmation" / group / f"seed-{s}" / "summary.csv")) for s in seeds
        ]
        assert float(head[column]) == pytest.approx(np.mean(values), rel=1e-12)
    import yaml

    base = yaml.safe_load((out / "confirmation" / "base" / "config.yaml").read_text())
    assert base["controller"]["ekf"]["q"] == 0.1 and base["controller"]["ekf"]["eta"] == 0.2  # the spec's own values
    assert {r["metric"] for r in rows[1:]} >= {"rms", "mad", "effort"}
    assert "Confirmation on fresh seeds" in (tuned / "first-report.html").read_text()


@pytest.mark.expensive
def test_confirm_zero_skips_it_and_a_bad_count_is_one_line(tmp_path):
    path = write(tmp_path, TUNE.replace("seeds: 2", "seeds: 1").replace("duration: 3", "duration: 0.3"))
    result = CliRunner().invoke(
        app, ["tune", "--no-figures", str(path), "--trials", "1", "--confirm", "0", "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 0 and not (tmp_path / "o" / "confirmation.csv").exists()
    result = CliRunner().invoke(
        app, ["tune", "--no-figures", str(path), "--trials", "1", "--confirm", "-3", "--out", str(tmp_path / "p")]
    )
    assert result.exit_code == 2 and "--confirm -3: a number of fresh seeds from 0 to 10000" in result.stderr
    assert not (tmp_path / "p").exists()


CONDITIONS_BASE = (
    "name: base\nduration: 0.5\nrobot: {chain: published}\ntrajectory: {kind: circle}\ncontroller: {kind: pid}\n"
)
CONDITIONS_TUNE = """\
name: across
base: base.yaml
seeds: 1
objective: mean(rms)
space:
  controller.kp: {low: 0.5, high: 3.0}
sampler: {kind: random, seed: 1}
conditions:
  ideal: {dt: 0.001}
  lag: {disturbance: [{kind: actuator, tau: 0.05}]}
  slow: {disturbance: [{kind: actuator, gain: 0.6}]}
aggregate: AGGREGATE
"""


@pytest.mark.expensive
@pytest.mark.parametrize("aggregate", ["worst", "mean"])
def test_a_trial_is_scored_under_every_condition_and_aggregated(tmp_path, aggregate):
    """trials.csv's objective_<condition> columns, each against an independent `neuralpd run` of the
    trial's kp under that condition, and the objective their worst (largest) or mean."""
    (tmp_path / "base.yaml").write_text(CONDITIONS_BASE)
    (tmp_path / "tune.yaml").write_text(CONDITIONS_TUNE.replace("AGGREGATE", aggregate))
    result = CliRunner().invoke(
        app,
        [
            "tune",
            "--no-figures",
            str(tmp_path / "tune.yaml"),
            "--trials",
            "2",
            "--confirm",
            "0",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader(open(tmp_path / "o" / "trials.csv")))
    assert list(rows[0])[:6] == ["number", "state", "objective", "objective_ideal", "objective_lag", "objective_slow"]
    under = {
        "ideal": [],
        "lag": ["disturbance=[{kind: actuator, tau: 0.05}]"],
        "slow": ["disturbance=[{kind: actuator, gain: 0.6}]"],
    }
    for row in rows:
        each = {}
        for name, sets in under.items():
            out = tmp_path / f"check-{row['number']}-{name}"
            args = ["run", str(tmp_path / "base.yaml"), "--set", f"controller.kp={row['controller.kp']}"]
            for s in sets:
                args += ["--set", s]
            assert CliRunner().invoke(app, [*args, "--set", "output.mcap=false", "--out", str(out)]).exit_code == 0
            rms = next(r for r in csv.DictReader(open(out / "summary.csv")) if r["metric"] == "rms")
            each[name] = np.mean([float(rms[a]) for a in ("e_x", "e_y", "e_z")])
            assert float(row[f"objective_{name}"]) == pytest.approx(each[name], rel=1e-12)
        expected = max(each.values()) if aggregate == "worst" else np.mean(list(each.values()))
        assert float(row["objective"]) == pytest.approx(expected, rel=1e-12)
    assert len({float(r["objective_slow"]) for r in rows} | {float(r["objective_ideal"]) for r in rows}) == 4


@pytest.mark.expensive
def test_a_changed_condition_is_refused_on_resume_and_an_old_record_resumes(tmp_path):
    (tmp_path / "base.yaml").write_text(CONDITIONS_BASE)
    text = CONDITIONS_TUNE.replace("AGGREGATE", "worst")
    (tmp_path / "tune.yaml").write_text(text)
    args = [
        "tune",
        "--no-figures",
        str(tmp_path / "tune.yaml"),
        "--trials",
        "1",
        "--confirm",
        "0",
        "--out",
        str(tmp_path / "o"),
    ]
    assert CliRunner().invoke(app, args).exit_code == 0
    (tmp_path / "tune.yaml").write_text(text.replace("tau: 0.05", "tau: 0.08"))
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2 and "the tune file changed conditions since this study began" in result.stderr


def test_a_best_value_whose_neighbours_diverged_is_said_so():
    """Optuna's own in-memory study: trials of ki above the best all diverged (FAIL with the divergence
    reason), so the best is the largest stable value; a best with stable trials on both sides says nothing."""
    import optuna

    from neuralpd.studies import tune

    space = {"controller.ki": tune.Range(low=1.0, high=1000.0, log=True)}
    dist = {"controller.ki": optuna.distributions.FloatDistribution(1.0, 1000.0, log=True)}
    study = optuna.create_study(direction="minimize")
    for ki, value in [(10.0, 3e-3), (120.0, 1e-3), (561.0, 6e-8), (586.0, None), (800.0, None)]:
        state = optuna.trial.TrialState.COMPLETE if value is not None else optuna.trial.TrialState.FAIL
        attrs = {} if value is not None else {"reason": tune.DIVERGED + " under lag"}
        study.add_trial(
            optuna.trial.create_trial(
                params={"controller.ki": ki}, distributions=dist, value=value, state=state, user_attrs=attrs
            )
        )
    assert tune.at_stability_edge(study, space, study.best_trial.params) == [
        "controller.ki = 561: every trial above 586 diverged; the best is the largest stable value, not an "
        "interior optimum"
    ]
    assert tune.at_stability_edge(study, space, {"controller.ki": 120.0}) == []  # stable trials on both sides
    # at its range's top edge too: widening would only add diverged trials, so only the stability is said
    near_top = {"controller.ki": tune.Range(low=1.0, high=570.0, log=True)}
    assert tune.at_edges(near_top, study.best_trial.params) == [
        "controller.ki: the best value 561 lies at the edge of its range [1, 570] (log scale): widen it"
    ]
    tuned = tune.TuneSpec.model_construct(space=near_top)
    assert tune.best_warnings(study, tuned) == tune.at_stability_edge(study, near_top, study.best_trial.params)


PLANT = "disturbance:\n- {kind: delay, steps: 20}\n- {kind: actuator, tau: 0.03, gain: 0.9}\n"


@pytest.mark.expensive
def test_a_plant_file_is_a_condition_and_a_resume_must_name_it_again(tmp_path):
    """--condition real=plant.yaml: trials.csv's objective_real is an independent `neuralpd run` of the
    trial under the plant file's disturbance list; the study's record holds it, so a resume without it is
    refused; and a malformed, clashing or unreadable condition is one line, exit 2, nothing made."""
    (tmp_path / "base.yaml").write_text(CONDITIONS_BASE)
    (tmp_path / "tune.yaml").write_text(CONDITIONS_TUNE.replace("AGGREGATE", "worst"))
    (tmp_path / "plant.yaml").write_text(PLANT)
    args = [
        "tune",
        "--no-figures",
        str(tmp_path / "tune.yaml"),
        "--trials",
        "2",
        "--confirm",
        "0",
        "--out",
        str(tmp_path / "o"),
    ]
    result = CliRunner().invoke(app, [*args, "--condition", f"real={tmp_path / 'plant.yaml'}"])
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader(open(tmp_path / "o" / "trials.csv")))
    assert "objective_real" in rows[0]
    for row in rows:
        out = tmp_path / f"check-{row['number']}"
        run = [
            *["run", str(tmp_path / "base.yaml"), "--set", f"controller.kp={row['controller.kp']}"],
            *["--set", "disturbance=[{kind: delay, steps: 20}, {kind: actuator, tau: 0.03, gain: 0.9}]"],
            *["--set", "output.mcap=false", "--out", str(out)],
        ]
        assert CliRunner().invoke(app, run).exit_code == 0
        rms = next(r for r in csv.DictReader(open(out / "summary.csv")) if r["metric"] == "rms")
        assert float(row["objective_real"]) == pytest.approx(np.mean([float(rms[a]) for a in ("e_x", "e_y", "e_z")]))
        each = [float(row[f"objective_{c}"]) for c in ("ideal", "lag", "slow", "real")]
        assert float(row["objective"]) == max(each)
    resumed = CliRunner().invoke(app, [*args[:4], "1", *args[5:]])
    assert resumed.exit_code == 2 and "the tune file changed conditions" in resumed.stderr
    for given, line in [
        ("real", "--condition real: NAME=PLANT.yaml, a condition's name and a plant file"),
        (f"lag={tmp_path / 'plant.yaml'}", "the tune file has a condition lag already"),
        (f"a b={tmp_path / 'plant.yaml'}", "a condition's name is letters, digits, _ and -"),
        (f"real={tmp_path / 'none.yaml'}", f"--condition real: {tmp_path / 'none.yaml'}: cannot read"),
    ]:
        out = tmp_path / "refused"
        refused = CliRunner().invoke(app, [*args[:-1], str(out), "--condition", given])
        assert refused.exit_code == 2 and line in refused.stderr and "Traceback" not in refused.output, given
        assert not out.exists()


@pytest.mark.expensive
def test_the_api_takes_plant_conditions_as_the_command_does(tmp_path):
    """neuralpd.tune(conditions={"real": plant.yaml}) is `tune --condition real=plant.yaml`: the same
    trials (the sampler's seed), the same objective_real to the last bit."""
    import neuralpd

    (tmp_path / "base.yaml").write_text(CONDITIONS_BASE)
    (tmp_path / "tune.yaml").write_text(CONDITIONS_TUNE.replace("AGGREGATE", "mean"))
    (tmp_path / "plant.yaml").write_text(PLANT)
    command = [
        "tune",
        "--no-figures",
        str(tmp_path / "tune.yaml"),
        "--trials",
        "1",
        "--confirm",
        "0",
        "--out",
        str(tmp_path / "c"),
    ]
    assert CliRunner().invoke(app, [*command, "--condition", f"real={tmp_path / 'plant.yaml'}"]).exit_code == 0
    api = neuralpd.tune(
        tmp_path / "tune.yaml", trials=1, confirm=0, out=tmp_path / "a", conditions={"real": tmp_path / "plant.yaml"}
    )
    (row,) = csv.DictReader(open(tmp_path / "c" / "trials.csv"))
    assert api.trials["objective_real"].iloc[0] == float(row["objective_real"])
    assert api.trials["objective"].iloc[0] == float(row["objective"])


def test_no_figures_writes_the_report_without_the_history(tmp_path):
    path = write(tmp_path, TUNE.replace("seeds: 2", "seeds: 1").replace("tpe", "random"))
    (tmp_path / "base.yaml").write_text(BASE.replace("duration: 3", "duration: 0.3"))
    out = tmp_path / "out"
    args = ["tune", str(path), "--trials", "2", "--confirm", "0", "--workers", "1", "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--no-figures"])
    assert result.exit_code == 0, result.output
    assert (out / "best.yaml").is_file() and len(list(csv.DictReader(open(out / "trials.csv")))) == 2
    assert not list(out.glob("history.*")) and "not drawn (--no-figures)" in (out / "report.html").read_text()
    result = CliRunner().invoke(app, args)  # two more trials, and the figures
    assert result.exit_code == 0, result.output
    assert (out / "history.svg").is_file() and "not drawn" not in (out / "report.html").read_text()
