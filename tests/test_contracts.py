"""The kinds' contracts (neuralpd.contracts): every built-in kind meets its Protocol, and a kind or a
plugin class that lacks a member is refused, naming it."""

import types

import pytest

from neuralpd import contracts
from neuralpd.controllers.registry import BUILTIN as CONTROLLERS
from neuralpd.disturbances.registry import MODELS as DISTURBANCES
from neuralpd.plugins import PluginError
from neuralpd.trajectories.registry import BUILTIN as TRAJECTORIES


@pytest.mark.parametrize(
    "modules,protocol",
    [
        (CONTROLLERS, contracts.ControllerKind),
        (TRAJECTORIES, contracts.TrajectoryKind),
        (DISTURBANCES, contracts.DisturbanceKind),
    ],
)
def test_every_builtin_kind_meets_its_contract(modules, protocol):
    for module in modules:
        assert isinstance(module, protocol) and contracts.missing(module, protocol) == [], module.__name__


def test_a_kind_without_its_step_is_refused_by_name():
    from neuralpd.controllers import pid

    broken = types.ModuleType("broken_pid")
    broken.__dict__.update({k: v for k, v in vars(pid).items() if k not in ("step", "__name__")})
    broken.n_weights = 3  # there, but not callable
    with pytest.raises(TypeError, match="broken_pid is not a ControllerKind: it lacks n_weights, step"):
        contracts.check_kinds([broken], contracts.ControllerKind)


def test_plugin_classes_are_checked_against_their_contract():
    from neuralpd.controllers.plugin import check_class as check_controller
    from neuralpd.trajectories.plugin import check_class as check_trajectory

    class NoStep:
        def position(self, t):
            return t

    check_trajectory(NoStep, "trajectory.entry")
    with pytest.raises(PluginError, match="NoStep has no step"):
        check_controller(NoStep, "controller.entry")
    with pytest.raises(PluginError, match="is not a class"):
        check_trajectory(NoStep(), "trajectory.entry")
