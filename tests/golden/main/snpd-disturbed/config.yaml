name: golden-snpd-disturbed
seed: 5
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
  start:
  - 0.5
  - 0.0
  - 0.45
  speed: 0.1
  wavelength: 1.0
  kind: sinusoid
  amplitude: 0.05
controller:
  init:
    kind: uniform
    low: 0.0
    high: 1.0
  trainer: ekf
  kind: snpd
  ekf:
    eta: 0.2
    p0: 1.0
    q: 0.1
    r: 0.001
  alpha: 1.0
  clip_weights: true
  lr: 1000.0
disturbance:
- kind: measurement_noise
  std:
  - 0.0005
  - 0.0005
  - 0.0005
- kind: floor
  std:
  - 0.02
  - 0.02
  - 0.05
  tau: 0.2
- kind: actuator
  tau: 0.05
  gain:
  - 1.0
  - 1.0
  - 1.0
  - 0.8
  - 0.8
  - 0.8
  - 0.8
  - 0.8
- kind: delay
  steps: 3
- kind: saturation
  max_speed:
  - 0.3
  - 0.3
  - 0.3
  - 0.3
  - 0.3
  - 0.3
  - 0.3
  - 0.3
- kind: joint_limits
  lower:
  - -2.95
  - 0.44
  - -2.64
  - -0.22
  - -2.92
  upper:
  - 2.95
  - 3.14
  - 2.55
  - 3.36
  - 2.92
divergence:
  max_joint_speed: 100.0
output:
  root: runs
  mcap: true
  rerun: false
