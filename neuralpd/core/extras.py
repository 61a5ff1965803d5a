"""The optional parts of neuralpd and the extras that install them.

The base install runs experiments (run, validate, export, ls, compare, paper); studies, bags, the
dynamics plant, the Gym env and RL each come with an extra. A command that needs a missing one says
so in one line naming the pip command, instead of a traceback (the command line maps
ModuleNotFoundError through `missing_line`; the Python API raises MissingExtra from `require`).
"""

import importlib
from types import ModuleType

from neuralpd.errors import NeuralpdError

# top-level module -> the extra that installs it (pyproject.toml's [project.optional-dependencies])
EXTRA_OF = {
    "dask": "studies",
    "distributed": "studies",
    "optuna": "studies",
    "pandas": "studies",
    "rosbags": "realrobot",
    "mujoco": "dynamics",
    "gymnasium": "gym",
    "stable_baselines3": "rl",
    "torch": "rl",
}


# how a module is named to a user where its import name is not its package's
SHOWN_AS = {"distributed": "dask.distributed", "stable_baselines3": "stable-baselines3"}


# rl: torch's CPU build from PyTorch's index (PyPI's Linux torch brings about 20 CUDA packages)
TORCH_CPU_INDEX = "https://download.pytorch.org/whl/cpu"


def install_command(extra: str) -> str:
    if extra == "rl":
        return f"pip install --extra-index-url {TORCH_CPU_INDEX} 'neuralpd[rl]'"
    return f"pip install 'neuralpd[{extra}]'"


class MissingExtra(NeuralpdError, ModuleNotFoundError):
    """An optional dependency is not installed: one line naming the extra and its pip command."""


def missing_line(exc: ModuleNotFoundError, doing: str) -> str | None:
    """The one line for a module an extra installs, or None when the missing module is no extra's
    (a real bug, or a plugin's own dependency: left to its traceback)."""
    root = (exc.name or "").split(".")[0]
    extra = EXTRA_OF.get(root)
    if extra is None:
        return None
    shown = SHOWN_AS.get(root, root)
    return f"{doing} needs {shown}, which neuralpd's {extra} extra installs: {install_command(extra)}"


def require(module: str, doing: str) -> ModuleType:
    """import_module(module), or MissingExtra's one line when its extra is not installed.

    Args:
        module: the module to import (``"pandas"``, ``"distributed.comm"``).
        doing: what needs it, as the message's subject (``"Run.summary"``, ``"sweep --engine dask"``).
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        line = missing_line(exc, doing)
        if line is None:
            raise
        raise MissingExtra(line) from None
