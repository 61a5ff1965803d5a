"""One seed per spec, split into named, independent random streams (Gymnasium's habit).

stream(seed, "controller.init") always gives the same generator for the same seed and name, and a
new name never shifts the draws of another, so adding a disturbance model leaves the weights alone.
"""

import zlib

import numpy as np


def stream(seed: int, name: str) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, zlib.crc32(name.encode())])))
