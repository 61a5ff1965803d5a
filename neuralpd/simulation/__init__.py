"""The closed loop: a compiled fast path and a plain Python reference path over any kinematics."""
