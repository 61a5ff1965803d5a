# Robustness study: the sinusoid in simulation under ideal conditions (as Table 6's test 1, smooth floor).
name: snpd-ideal
seed: 0
duration: 20.0
robot:
  chain: published
trajectory:
  kind: sinusoid
controller:
  kind: snpd
disturbance: []
