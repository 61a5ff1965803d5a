# Table2: circle trajectory in simulation, pid, on the chain of the authors' code (it made the published numbers).
name: table2-pid
seed: 0
duration: 60.0
dt: 0.001
robot:
  chain: published
trajectory:
  kind: circle
controller:
  kind: pid
  kp: 1.5
  ki: 0.001
  kd: 0.5
