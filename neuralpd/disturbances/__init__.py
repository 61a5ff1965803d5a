"""Disturbance and unmodeled-dynamics models between the controller's command and the joints: one file
per model (spec model, builder, compiled stage), listed and chained in registry.py."""
