import os

import numpy as np
import pytest

from neuralpd.spec.load import validate_spec


@pytest.fixture
def make_spec():
    """Build a validated spec from a partial dict (trajectory and controller default to rose + PID)."""

    def build(**fields):
        data = {"trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}
        data.update(fields)
        return validate_spec(data, "test-spec")

    return build


@pytest.fixture
def rng():
    return np.random.default_rng(20210208)


def require_shared_data(path):
    """Skip (saying why) when the authors' logs are absent, except under CI=true where that fails."""
    if not (path / "Experimental results").is_dir():
        message = f"the authors' youBot logs are not at {path} (set YOUBOT_LOGS)"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)
