name: golden-pid-pinocchio
duration: 0.5
backend: pinocchio
trajectory: {kind: line}
controller: {kind: pid}
