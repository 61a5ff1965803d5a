"""Experiment specs: pydantic models (models.py) and loading with overrides and readable errors (load.py)."""
