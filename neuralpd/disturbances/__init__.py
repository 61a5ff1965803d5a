"""Disturbance and unmodeled-dynamics models between the controller's command and the joints: one file
per model (spec model, the plant fields it owns, its compiled hooks), listed and chained in registry.py;
users' models in plugin.py."""
