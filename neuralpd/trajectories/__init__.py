"""Reference trajectories x_r(t): one file per kind (spec model and position function), registry.py
lists them. The paper writes them in the step index k; like the authors' code they are evaluated at
t_k = k dt."""
