"""Putting runs side by side: loading run directories (runs.py), paper alignment (alignment.py),
comparison tables and reports (compare.py), figures (figures.py)."""

import matplotlib

matplotlib.use("Agg")  # every figure of the package goes to a file: no display is needed, or opened
