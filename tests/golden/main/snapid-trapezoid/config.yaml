name: golden-snapid-trapezoid
seed: 0
duration: 1.0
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
  start:
  - 0.5
  - 0.0
  - 0.45
  speed: 0.1
  wavelength: 1.0
  kind: trapezoid
  amplitude: 0.08
  clip:
  - 0.4
  - 0.5
controller:
  kind: snapid
  K:
  - 2.5
  - 2.5
  - 2.5
  eta:
  - 1.0e-05
  - 1.0e-05
  - 1.0e-05
  w0:
  - 1.0
  - 0.0
  - 0.0
disturbance: []
divergence:
  max_joint_speed: 100.0
output:
  root: runs
  mcap: true
  rerun: false
