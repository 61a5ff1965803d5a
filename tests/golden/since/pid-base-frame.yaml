# A fixed dt with the two models found in the real logs: the base's frame and the controllers' Jacobian error.
name: golden-pid-base-frame
seed: 1
duration: 2.0
robot: {chain: published}
trajectory: {kind: sinusoid}
controller: {kind: pid}
disturbance:
  - {kind: base_frame}
  - {kind: jacobian_error, dy_dyaw: 0.14}
  - {kind: floor, std: [0.01, 0.01, 0.02]}
