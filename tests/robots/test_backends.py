"""Whole runs agree across the compiled loop, the Python loop and the Pinocchio backend."""

import numpy as np
import pytest

from neuralpd.pipeline.experiment import simulate_spec


@pytest.mark.expensive
@pytest.mark.parametrize("chain", ["published", "paper"])
def test_compiled_python_and_pinocchio_runs_agree(make_spec, chain):
    base = dict(duration=10.0, robot={"chain": chain}, trajectory={"kind": "circle"}, controller={"kind": "pid"})
    compiled = simulate_spec(make_spec(backend="analytic", **base), path="compiled")
    python = simulate_spec(make_spec(backend="analytic", **base), path="python")
    pinocchio = simulate_spec(make_spec(backend="pinocchio", **base))
    assert compiled.steps == python.steps == pinocchio.steps == 10000
    np.testing.assert_allclose(python.x, compiled.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pinocchio.x, compiled.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pinocchio.q, compiled.q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(pinocchio.qdot, compiled.qdot, rtol=0, atol=1e-10)


def test_runs_track_and_use_the_null_space(make_spec):
    """A closed loop, not a replay: the error shrinks from the start offset, and k0 moves the joints."""
    spec = make_spec(trajectory={"kind": "circle"})
    trace = simulate_spec(spec)
    assert np.linalg.norm(trace.e[0]) > 0.05 and np.abs(trace.e[-5000:]).max() < 0.03
    no_null = simulate_spec(make_spec(trajectory={"kind": "circle"}, redundancy={"k0": 0.0}))
    assert np.abs(no_null.q - trace.q).max() > 1e-2  # a different joint motion ...
    np.testing.assert_allclose(no_null.x, trace.x, atol=5e-4)  # ... for nearly the same tool path


@pytest.mark.expensive
def test_exact_gradient_runs(make_spec):
    """The text's exact dm/dq: the same on both backends; against the published central differences the
    joints move by ~5e-8 rad and the tool path by ~1e-13 m, so the tables keep every digit."""
    base = dict(duration=10.0, robot={"chain": "published"}, trajectory={"kind": "circle"}, controller={"kind": "pid"})
    exact = simulate_spec(make_spec(redundancy={"gradient": "exact"}, **base))
    pinocchio = simulate_spec(make_spec(backend="pinocchio", redundancy={"gradient": "exact"}, **base))
    central = simulate_spec(make_spec(**base))
    np.testing.assert_allclose(pinocchio.x, exact.x, rtol=0, atol=1e-12)
    assert 1e-10 < np.abs(exact.q - central.q).max() < 1e-6
    assert np.abs(exact.x - central.x).max() < 1e-12
