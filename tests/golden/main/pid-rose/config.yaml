name: golden-pid-rose
seed: 0
duration: 2.0
dt: 0.001
robot:
  model: youbot
  chain: published
  d5: 0.2174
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
  kind: rose
  center:
  - 0.5
  - 0.0
  - 0.45
  radius: 0.035
  petal_amplitude: 0.015
  petal_omega: 1.8849555921538759
  omega: 0.6283185307179586
controller:
  kind: pid
  kp:
  - 1.5
  - 1.4
  - 1.3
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
