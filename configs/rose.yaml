# The paper's rose trajectory (Table 3) with the discrete PID, on the chain of the authors' code.
name: rose-pid
seed: 0
duration: 60.0
dt: 0.001
robot:
  chain: published
backend: analytic
trajectory:
  kind: rose
controller:
  kind: pid
  kp: 1.5
  ki: 0.001
  kd: 0.5
