name: golden-pid-rose
duration: 2.0
robot: {chain: published}
trajectory: {kind: rose}
controller: {kind: pid, kp: [1.5, 1.4, 1.3]}
