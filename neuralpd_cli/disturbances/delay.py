"""Commands reach the plant a number of steps late."""

from typing import Literal

from numba import njit
from pydantic import Field

from neuralpd_cli.spec.types import Strict

KIND = "delay"


class Spec(Strict):
    """Commands reach the plant `steps` steps late (zero velocity until the first arrives)."""
    kind: Literal["delay"]
    steps: int = Field(ge=1, le=100000)

    def fit_robot(self, robot) -> list[str]:
        return []


def build(m: Spec, ctx) -> dict:
    return {"delay": m.steps}


@njit(cache=True)
def stage(k, c, delay, buffer):
    """Swap c with the command of step k - delay held in the ring buffer (zeros before the first)."""
    if delay > 0:
        slot = k % delay
        for i in range(c.shape[0]):
            c[i], buffer[slot, i] = buffer[slot, i], c[i]
