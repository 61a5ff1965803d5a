"""Compiled plugin controllers: a class whose `step` is a numba @njit function runs on the compiled
loop, at the speed of a built-in (docs: guides/controllers.md, "Compiled plugins").

    class MyController:
        Params: type[pydantic.BaseModel]             # optional, as for any plugin
        weights_in_state = False                     # True: the state's first array is the (3, n) weights
        def init(self, params, rng, dt) -> tuple:    # plain Python: floats and float64 arrays
        step = numba.njit(my_step)                   # my_step(state, obs) -> (state, u), u float64 (3,)

The class is made without arguments. The state goes in and comes back out of each step; numba
needs its types to stay the same, which the first (probe) step checks.
"""

import re

import numpy as np
from numba.core.dispatcher import Dispatcher

from neuralpd.errors import one_line

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_HEADERS = ("Failed in ", "During: ", "File ", "Traceback", "^", "- ", "No implementation of function")


def step_of(cls):
    """The class's `step` as declared (a numba dispatcher is a descriptor: attribute access through an
    instance would bind it)."""
    for klass in getattr(cls, "__mro__", ()):
        if "step" in vars(klass):
            return vars(klass)["step"]
    return None


def is_compiled(cls) -> bool:
    """Whether a plugin class brings a compiled step (its `step` is a numba dispatcher)."""
    return isinstance(step_of(cls), Dispatcher)


def numba_line(exc: BaseException) -> str:
    """numba's first relevant line of a compilation error (its message opens with pipeline headers)."""
    text = _ANSI.sub("", str(exc))
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith(_HEADERS) and not line.endswith(":"):
            return one_line(line)
    return one_line(text) or type(exc).__name__


def check_state(state, what: str) -> tuple:
    """state as a compiled plugin's init or step returned it: a tuple of floats and float64 arrays
    (ValueError naming the item that is not)."""
    if not isinstance(state, tuple):
        raise ValueError(f"{what} returned {type(state).__name__}, not a tuple of floats and float64 arrays")
    for i, item in enumerate(state):
        if isinstance(item, np.ndarray):
            if item.dtype != np.float64:
                raise ValueError(f"{what}: state item {i} is an array of {item.dtype}, not float64")
        elif not isinstance(item, float):
            raise ValueError(f"{what}: state item {i} is {type(item).__name__}, not a float or float64 array")
    return state


def state_weights(state, cls_name: str) -> int:
    """The number of weights per axis of a weights_in_state class's state (its first item, (3, n))."""
    w = state[0] if state else None
    if not isinstance(w, np.ndarray) or w.ndim != 2 or w.shape[0] != 3:
        raise ValueError(
            f"{cls_name}: weights_in_state is set but the state's first item is not a (3, n) float64 array"
        )
    return w.shape[1]
