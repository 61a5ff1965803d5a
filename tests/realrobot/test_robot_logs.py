"""The published chain is the chain of the authors' robot: FK of their logged joints gives their
logged end-effector positions."""

import numpy as np
import pytest
from conftest import require_shared_data

from neuralpd.log import robot_runs
from neuralpd.realrobot import logs as robot_logs
from neuralpd.robots import analytic, youbot


@pytest.mark.expensive
def test_fk_reproduces_every_logged_position():
    root = robot_logs.logs_root()
    require_shared_data(root)
    folders = robot_runs.run_folders(root)
    assert len(folders) >= 7
    g = youbot.geometry("published")
    for folder in folders:
        run = robot_runs.read_run(folder)
        x = np.array([analytic.fk_position(q, g) for q in run.q])
        assert np.abs(x - run.x).max() < 1e-6, folder
        np.testing.assert_allclose(run.e, run.x_ref - run.x, atol=1e-9)


def test_paper_chain_does_not_fit_the_logs():
    root = robot_logs.logs_root()
    require_shared_data(root)
    run = robot_runs.read_run(robot_runs.run_folders(root)[0])
    g = youbot.geometry("paper", youbot.D5_PUBLISHED)
    x = np.array([analytic.fk_position(q, g) for q in run.q])
    assert np.abs(x - run.x).max() > 1e-4


def test_malformed_log_names_the_file(tmp_path):
    for stem, rows in robot_runs.FILES.items():
        np.savetxt(tmp_path / f"{stem}.dat", np.zeros((rows, 5)))
    np.savetxt(tmp_path / "q.dat", np.zeros((7, 5)))
    with pytest.raises(robot_runs.LogError, match=r"q\.dat: expected 8 row"):
        robot_runs.read_run(tmp_path)
    np.savetxt(tmp_path / "q.dat", np.zeros((8, 4)))
    with pytest.raises(robot_runs.LogError, match=r"q\.dat: 4 samples, but t\.dat has 5"):
        robot_runs.read_run(tmp_path)


def test_a_logged_run_is_a_trace_of_the_field_tables_names():
    """RobotRun is a step_record.Trace (t, x, x_ref, q, qdot by the field table), keeping the log's own e; a
    run directory's log reads back with e = x_ref - x."""
    from neuralpd.log.robot_runs import RobotRun
    from neuralpd.log.step_record import Trace

    t = np.arange(1, 4) * 0.01
    x, x_ref = np.zeros((3, 3)), np.ones((3, 3))
    logged_e = x_ref - x + 1e-15
    run = RobotRun("somewhere", t, x, x_ref, logged_e, np.zeros((3, 8)), np.full((3, 8), 0.1))
    assert isinstance(run, Trace) and run.folder.name == "somewhere"
    assert run.e is logged_e and np.array_equal(run.qdot, np.full((3, 8), 0.1)) and run["x_ref"] is x_ref
    assert set(run.keys()) >= {"t", "x", "x_ref", "e", "q", "qdot"}
