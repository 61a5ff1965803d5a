# Robustness study: the sinusoid in simulation under a rough floor and a load, modelled as actuator lag and gain (as Table 6's test 3).
name: snpd-load
seed: 0
duration: 20.0
robot:
  chain: published
trajectory:
  kind: sinusoid
controller:
  kind: snpd
disturbance:
  - kind: floor
    std: [0.02, 0.02, 0.05]
    tau: 0.2
  - kind: actuator       # a 1.5 kg load: slower, weaker arm joints
    tau: 0.05
    gain: [1, 1, 1, 0.8, 0.8, 0.8, 0.8, 0.8]
