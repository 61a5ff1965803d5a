"""Experiment specs, lowest first: the step times a spec runs at (timing.py), the pydantic models
(models.py), and loading with overrides and readable errors (load.py)."""
