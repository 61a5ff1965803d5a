name: golden-pid-pinocchio
seed: 0
duration: 0.5
dt: 0.001
robot:
  model: youbot
  chain: paper
  d5: 0.2175
  q0:
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  - 1.5707963267948966
  - -0.7853981633974483
  - 0.7853981633974483
  - 0.0
backend: pinocchio
redundancy:
  k0: 0.2
  gradient: central
  gradient_step: 0.001
trajectory:
  kind: line
  start:
  - 0.5
  - 0.0
  - 0.45
  speed: 0.1
controller:
  kind: pid
  kp:
  - 1.5
  - 1.5
  - 1.5
  ki:
  - 0.001
  - 0.001
  - 0.001
  kd:
  - 0.5
  - 0.5
  - 0.5
disturbance: []
divergence:
  max_joint_speed: 100.0
output:
  root: runs
  mcap: true
  rerun: false
