# Robustness study: the sinusoid in simulation under a rough floor (as Table 6's test 2).
name: snpd-floor
seed: 0
duration: 20.0
robot:
  chain: published
trajectory:
  kind: sinusoid
controller:
  kind: snpd
disturbance:
  - kind: floor          # a rough floor: coloured noise on the base velocities
    std: [0.02, 0.02, 0.05]
    tau: 0.2
