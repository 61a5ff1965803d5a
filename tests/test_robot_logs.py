"""The published chain is the chain of the authors' robot: FK of their logged joints gives their
logged end-effector positions."""

import numpy as np
import pytest

from conftest import require_shared_data
from neuralpd.realrobot import logs as robot_logs
from neuralpd.robots import analytic, youbot


def test_fk_reproduces_every_logged_position():
    root = robot_logs.logs_root()
    require_shared_data(root)
    folders = robot_logs.run_folders(root)
    assert len(folders) >= 7
    g = youbot.geometry("published")
    for folder in folders:
        run = robot_logs.read_run(folder)
        x = np.array([analytic.fk_position(q, g) for q in run.q])
        assert np.abs(x - run.x).max() < 1e-6, folder
        np.testing.assert_allclose(run.e, run.x_ref - run.x, atol=1e-9)


def test_paper_chain_does_not_fit_the_logs():
    root = robot_logs.logs_root()
    require_shared_data(root)
    run = robot_logs.read_run(robot_logs.run_folders(root)[0])
    g = youbot.geometry("paper", youbot.D5_PUBLISHED)
    x = np.array([analytic.fk_position(q, g) for q in run.q])
    assert np.abs(x - run.x).max() > 1e-4


def test_malformed_log_names_the_file(tmp_path):
    for stem, rows in robot_logs.FILES.items():
        np.savetxt(tmp_path / f"{stem}.dat", np.zeros((rows, 5)))
    np.savetxt(tmp_path / "q.dat", np.zeros((7, 5)))
    with pytest.raises(robot_logs.LogError, match=r"q\.dat: expected 8 row"):
        robot_logs.read_run(tmp_path)
    np.savetxt(tmp_path / "q.dat", np.zeros((8, 4)))
    with pytest.raises(robot_logs.LogError, match=r"q\.dat: 4 samples, but t\.dat has 5"):
        robot_logs.read_run(tmp_path)
