name: golden-mnpd-circle
seed: 1
duration: 1.0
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
backend: analytic
redundancy:
  k0: 0.2
  gradient: central
  gradient_step: 0.001
trajectory:
  kind: circle
  center:
  - 0.5
  - 0.0
  - 0.45
  radius: 0.05
  omega: 0.6283185307179586
controller:
  init:
    kind: uniform
    low: 0.0
    high: 1.0
  trainer: ekf
  kind: mnpd
  hidden: 4
  output: tanh
  ekf:
    eta: 0.05
    p0: 1.0
    q: 0.1
    r: 0.001
  lr: 1.0
disturbance: []
divergence:
  max_joint_speed: 100.0
output:
  root: runs
  mcap: true
  rerun: false
