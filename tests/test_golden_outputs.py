"""The redesigned core writes the same bytes as main did before it (tests/golden/sha256.json was
made by main at 79f8bdd): config.yaml, summary.csv, log.mcap, weights.json and the export, for PID,
SNA-PID, SNPD, MNPD, Pinocchio and every disturbance model."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from neuralpd_cli.cli import app
from neuralpd_cli.experiment import simulate_spec
from neuralpd_cli.spec.load import load_spec

GOLDEN = Path(__file__).parent / "golden"
EXPECTED = json.loads((GOLDEN / "sha256.json").read_text())


@pytest.mark.parametrize("name", sorted(EXPECTED))
@pytest.mark.parametrize("block_steps", [100_000, 7])
def test_outputs_are_byte_identical_to_main(tmp_path, name, block_steps):
    """Streamed in blocks of 7 steps or whole, every file is main's (which held the run in memory)."""
    out = tmp_path / name
    result = CliRunner().invoke(app, ["run", str(GOLDEN / f"{name}.yaml"), "--out", str(out),
                                      "--block-steps", str(block_steps)])
    assert result.exit_code == 0, result.output
    export = CliRunner().invoke(app, ["export", str(out)])
    assert export.exit_code == 0
    got = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in out.iterdir() if p.name != "run.json"}
    got["export.csv"] = hashlib.sha256(export.stdout_bytes).hexdigest()
    assert got == EXPECTED[name]


@pytest.mark.parametrize("name,path", [("snpd-disturbed", "compiled"), ("snpd-disturbed", "python"),
                                       ("mnpd-circle", "compiled")])
def test_blocks_of_any_size_give_the_same_run(name, path):
    spec = load_spec(GOLDEN / f"{name}.yaml")
    whole = simulate_spec(spec, path=path)
    blocked = simulate_spec(spec, path=path, block_steps=7)
    assert blocked.steps == whole.steps
    for field in whole.keys():
        np.testing.assert_array_equal(getattr(blocked, field), getattr(whole, field), err_msg=field)
