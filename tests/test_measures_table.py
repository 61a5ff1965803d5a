"""A new measure is one entry of metrics.MEASURES: added to a copy of metrics.py (in a subprocess, so
that nothing else sees it), it appears in summary.csv, computed block by block by its own streamed
form and equal to its batch form on the whole run, in the comparison's tables and stats.csv, in the
sentences with its words and unit, and as a tune objective; and the derived tuples, headings and
directions come from the table."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from neuralpd import metrics

ENTRY = """    Measure("peak_u", "peak command", "peak |u| (m/s)", "m/s", LOWER, lambda r: np.max(np.abs(r.u), axis=0),
            PeakCommand, group="effort", headline=True),
"""

ACCUMULATOR = '''class PeakCommand:
    """max |u| per axis, block by block (the new measure's streamed form)."""

    def __init__(self, settings):
        self.peak = np.zeros(3)

    def update(self, block):
        self.peak = np.maximum(self.peak, np.max(np.abs(block.u), axis=0))

    def finish(self):
        return self.peak.copy()


MEASURES: tuple[Measure, ...] = ('''

SCRIPT = """
import importlib.util, sys
from pathlib import Path
import neuralpd
source = (Path(neuralpd.__file__).parent / "metrics.py").read_text()
assert source.count("MEASURES: tuple[Measure, ...] = (") == 1 and source.count("\\n)\\nBY_NAME") == 1
source = source.replace("MEASURES: tuple[Measure, ...] = (", {accumulator!r})
source = source.replace("\\n)\\nBY_NAME", "\\n" + {entry!r} + ")\\nBY_NAME")
spec = importlib.util.spec_from_loader("neuralpd.metrics", loader=None)
module = importlib.util.module_from_spec(spec)
module.__file__ = "metrics.py"
sys.modules["neuralpd.metrics"] = module
exec(compile(source, "metrics.py", "exec"), module.__dict__)
neuralpd.metrics = module
from neuralpd.cli import main
sys.argv = ["neuralpd", *sys.argv[1:]]
main()
"""


def neuralpd_with_the_new_measure(*args, cwd):
    script = SCRIPT.format(accumulator=ACCUMULATOR, entry=ENTRY)
    return subprocess.run([sys.executable, "-c", script, *args], cwd=cwd, capture_output=True, text=True, timeout=600)


@pytest.mark.expensive
def test_a_new_measure_is_one_entry(tmp_path):
    for kind in ("pid", "snpd"):
        (tmp_path / f"{kind}.yaml").write_text(
            textwrap.dedent(f"""\
            name: {kind}
            duration: 0.4
            trajectory: {{kind: circle}}
            controller: {{kind: {kind}}}
            disturbance: [{{kind: measurement_noise, std: 0.0005}}]
            """)
        )
        done = neuralpd_with_the_new_measure("run", f"{kind}.yaml", "--seeds", "4", "--out", kind, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
    from neuralpd import rundir
    from neuralpd.log.reader import read_log

    summary = rundir.read_summary(tmp_path / "snpd" / "seed-1" / "summary.csv")
    assert list(summary)[-1] == "peak_u" and list(summary)[:-1] == list(metrics.names())
    trace = read_log(tmp_path / "snpd" / "seed-1" / "log.mcap")
    np.testing.assert_array_equal(summary["peak_u"], np.max(np.abs(trace.u), axis=0))  # streamed = batch
    done = neuralpd_with_the_new_measure(
        "compare", "--no-figures", "pid", "snpd", "--primary", "peak_u.y", "--out", "c", cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    stats_csv = (tmp_path / "c" / "stats.csv").read_text()
    assert "pid,snpd,peak_u,y," in stats_csv and ",primary,1," in stats_csv
    report = (tmp_path / "c" / "comparison.md").read_text()
    assert "snpd's peak command on y is" in report and " m/s against " in report and "(Holm, primary)" in report


def test_the_derived_names_come_from_the_table():
    assert metrics.ALL_METRICS == tuple(m.name for m in metrics.MEASURES) == metrics.names()
    assert metrics.METRICS == ("rms", "mad", "medad", "max_abs", "iae", "mean", "settle_1mm")
    assert metrics.heading("max_abs") == "max abs e (m)" and metrics.heading("settle_0.5mm") == "settle 0.5 mm (s)"
    assert (
        metrics.measure("settle_2mm").direction == metrics.LOWER
        and metrics.measure("mean").direction == metrics.TWO_SIDED
    )
    assert not metrics.measure("qdot_peak_ratio").per_axis and metrics.measure("rms").per_axis
    rng = np.random.default_rng(0)
    n = 500
    r = metrics.RunArrays(
        rng.normal(size=(n, 3)) * 1e-3,
        np.arange(1, n + 1) * 1e-3,
        rng.normal(size=(n, 3)),
        np.full(n, 1e-3),
        rng.normal(size=(n, 8)),
        rng.random((n, 8)) < 0.1,
        np.full(8, 2.0),
        0.2,
    )
    batch = metrics.measure_all(r)
    streamed = metrics.RunMeasures(None, r.speed_limit, steady=0.2)
    for k in range(0, n, 77):  # blocks of another size than any
        s = slice(k, k + 77)
        streamed.update(r.e[s], r.t[s], r.u[s], r.qdot[s], r.limited[s])
    got = streamed.finish()
    assert list(got) == list(batch)
    for name in batch:
        np.testing.assert_allclose(got[name], batch[name], rtol=1e-12, err_msg=name)
