# Table3: rose trajectory in simulation, pid, on the chain of the authors' code (it made the published numbers).
name: table3-pid
seed: 0
duration: 60.0
dt: 0.001
robot:
  chain: published
trajectory:
  kind: rose
controller:
  kind: pid
  kp: 1.5
  ki: 0.001
  kd: 0.5
