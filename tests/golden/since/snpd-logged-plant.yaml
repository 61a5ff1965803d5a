# Logged timing, logged reference and first pose (timing.path and trajectory.path are set to the authors'
# npd/Prueba_4 by the test), under per-joint delay, lags, gains and limits, the base frame and the Jacobian error.
name: golden-snpd-logged-plant
seed: 3
duration: 3.0
timing: {kind: log, path: PRUEBA_4}
robot: {chain: published, q0: log}
trajectory: {kind: log, path: PRUEBA_4}
controller: {kind: snpd}
disturbance:
  - {kind: delay, seconds: [0, 0, 0, 0.012, 0.012, 0.012, 0.012, 0]}
  - {kind: actuator, tau: [0.08, 0.08, 0.1, 0.3, 0.25, 0.2, 0.2, 0.0], gain: [1, 1, 1, 0.8, 0.7, 0.7, 0.9, 1]}
  - {kind: saturation, max_speed: [1, 1, 1, 0.4, 0.35, 0.3, 0.45, 1]}
  - {kind: base_frame}
  - {kind: jacobian_error, dy_dyaw: 0.14}
