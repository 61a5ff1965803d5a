name: golden-snpd-disturbed
seed: 5
duration: 2.0
robot: {chain: published}
trajectory: {kind: sinusoid}
controller: {kind: snpd}
disturbance:
  - {kind: measurement_noise, std: 0.0005}
  - {kind: floor, std: [0.02, 0.02, 0.05]}
  - {kind: actuator, tau: 0.05, gain: [1, 1, 1, 0.8, 0.8, 0.8, 0.8, 0.8]}
  - {kind: delay, steps: 3}
  - {kind: saturation, max_speed: 0.3}
  - {kind: joint_limits}
