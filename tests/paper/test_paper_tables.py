"""The deterministic rows of Tables 2 and 3 reproduce in every printed digit (published chain)."""

import pytest

from neuralpd import metrics
from neuralpd.paper.published import TABLES, printed
from neuralpd.pipeline.experiment import simulate_spec

PAPER_PID = {"kind": "pid", "kp": 1.5, "ki": 0.001, "kd": 0.5}


@pytest.mark.parametrize("table,trajectory", [("table2", "circle"), ("table3", "rose")])
def test_pid_rows(make_spec, table, trajectory):
    spec = make_spec(robot={"chain": "published"}, trajectory={"kind": trajectory}, controller=PAPER_PID)
    trace = simulate_spec(spec)
    assert trace.status == "ok" and trace.steps == 60000
    summary = metrics.summarize(trace.e, trace.t)
    for measure in ("rms", "mad"):
        got = [printed(v) for v in summary[measure]]
        assert got == [printed(v) for v in TABLES[table]["PID"][measure]], measure


def test_paper_chain_is_close_but_not_equal(make_spec):
    """The paper's chain (Eq. 20) is a different plant: same order of error, different digits."""
    spec = make_spec(robot={"chain": "paper"}, trajectory={"kind": "circle"}, controller=PAPER_PID)
    rms = metrics.rms(simulate_spec(spec).e)
    published = TABLES["table2"]["PID"]["rms"]
    assert [printed(v) for v in rms] != [printed(v) for v in published]
    assert all(0.5 < r / p < 2 for r, p in zip(rms, published))
