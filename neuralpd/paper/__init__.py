"""Reproducing the paper: its published numbers (published.py) and the builder of its tables,
figures and report (build.py)."""
