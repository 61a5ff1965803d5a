"""The robot models a spec can name (`robot.model`), and the robot of a run.

A model is one entry of MODELS: its spec (the `robot:` section), the Robot class that builds it (named,
imported on use: a closed form brings its compiled code), and the kinematics backends it runs on, the
first its default. A closed-form robot is one entry here plus its files (youbot.py: the spec and
geometry; youbot_robot.py: the Robot; analytic.py: the compiled closed form; dh_reference.py and
pinocchio_backend.py: the reference paths it is tested against); a URDF robot needs no code at all.
"""

from dataclasses import dataclass
from importlib import import_module
from typing import Literal

from neuralpd.robots import urdf, youbot


@dataclass(frozen=True)
class RobotModel:
    model: str  # robot.model in a spec
    Spec: type  # its pydantic model (with model: Literal[...])
    robot: str  # "module:Class" of its Robot
    backends: tuple[Literal["analytic", "pinocchio"], ...]  # the kinematics backends it runs on, the default first

    def build(self, spec):
        module, _, name = self.robot.partition(":")
        return getattr(import_module(module), name)(spec)


MODELS = (
    RobotModel("youbot", youbot.Spec, "neuralpd.robots.youbot_robot:YoubotRobot", ("analytic", "pinocchio")),
    RobotModel("urdf", urdf.Spec, "neuralpd.robots.urdf:UrdfRobot", ("pinocchio",)),
)
BY_MODEL = {m.model: m for m in MODELS}
SPECS = tuple(m.Spec for m in MODELS)
DEFAULT = MODELS[0].model  # a robot section without `model:` is the youBot's


def build_robot(spec):
    """The Robot of a robot spec."""
    return BY_MODEL[spec.model].build(spec)


def backend_problem(model: str, backend: str) -> str | None:
    """Why a backend cannot run a robot model, or None."""
    entry = BY_MODEL[model]
    if backend in entry.backends:
        return None
    if backend == "analytic":
        return "analytic is the youBot's closed form; robots from a URDF run on pinocchio"
    return f"{backend} does not run a {model} robot (it runs on {', '.join(entry.backends)})"
