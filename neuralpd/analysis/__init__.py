"""Putting runs side by side: loading run directories (runs.py), paper alignment (alignment.py),
comparison tables and reports (compare.py), figures (figures.py)."""
