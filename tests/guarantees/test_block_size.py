"""summary.csv does not depend on --block-steps: every streamed sum adds the same terms in the same
order whatever the block boundaries (u_tv, the torques' sums and the energy were summed block by block
and then added, so their last digits moved with the block size)."""

import hashlib
from pathlib import Path

import pytest

from neuralpd.pipeline.runner import BLOCK_STEPS, run_experiment
from neuralpd.spec.load import validate_spec


def summary_bytes(spec, tmp_path: Path, block_steps: int) -> bytes:
    out = tmp_path / f"blocks-{block_steps}"
    run_experiment(spec, out, block_steps=block_steps)
    return (out / "summary.csv").read_bytes()


@pytest.mark.expensive
@pytest.mark.parametrize(
    "duration, sizes",
    [
        (30.0, [BLOCK_STEPS, 7000, 997, 30000, 41]),  # the default's two blocks, and others, over 30 s
        (2.0, [BLOCK_STEPS, 1, 3]),  # blocks of one step (a quarter of a millisecond each: over a short run)
    ],
)
def test_an_snpd_run_has_the_same_summary_for_any_block_size(tmp_path, duration, sizes):
    fields = {"duration": duration, "trajectory": {"kind": "rose"}, "controller": {"kind": "snpd"}}
    spec = validate_spec({**fields, "output": {"mcap": False}}, "snpd")
    digests = {n: hashlib.sha256(summary_bytes(spec, tmp_path, n)).hexdigest() for n in sizes}
    assert len(set(digests.values())) == 1, digests


def test_a_dynamics_run_has_the_same_summary_for_any_block_size(tmp_path):
    spec = validate_spec(
        {
            "duration": 1.5,
            "trajectory": {"kind": "circle"},
            "controller": {"kind": "snpd"},
            "dynamics": {"kind": "mujoco", "payload": {"mass": 0.2}},
            "output": {"mcap": False},
            "metrics": {"window": [0.2, 1.5]},
        },
        "dynamics",
    )
    digests = {n: hashlib.sha256(summary_bytes(spec, tmp_path, n)).hexdigest() for n in (BLOCK_STEPS, 700, 333, 1)}
    assert len(set(digests.values())) == 1, digests
