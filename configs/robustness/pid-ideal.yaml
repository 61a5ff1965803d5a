# Robustness study: the sinusoid in simulation under ideal conditions (as Table 6's test 1, smooth floor).
name: pid-ideal
seed: 0
duration: 20.0
robot:
  chain: published
trajectory:
  kind: sinusoid
controller:
  kind: pid
  kp: 1.5
  ki: 0.001
  kd: 0.5
disturbance: []
