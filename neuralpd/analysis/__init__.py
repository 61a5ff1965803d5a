"""Putting runs side by side, lowest first: the groups of a comparison and their tests (groups.py), run
directories loaded for comparison (runs.py), `neuralpd ls` (listing.py); the paper's alignment
(alignment.py), curves over a swept key (factor_curves.py), figures (figures.py), methods across tasks
(tasks.py); and `neuralpd compare` over all of them (compare.py)."""

import matplotlib

matplotlib.use("Agg")  # every figure of the package goes to a file: no display is needed, or opened
