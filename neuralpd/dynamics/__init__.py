"""The dynamics plant: a spec's `dynamics: {kind: mujoco, ...}` puts the robot in MuJoCo, with inertia,
gravity, velocity servos with torque limits and a payload, under the same controllers, trajectories and
disturbance chain (docs: guides/dynamics.md). spec.py holds the spec's part, youbot.py the youBot's
published inertial data and its model, mjcf.py the MuJoCo model of a robot, plant.py the plant a run
steps."""
