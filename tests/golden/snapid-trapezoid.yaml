name: golden-snapid-trapezoid
duration: 1.0
robot: {chain: published}
trajectory: {kind: trapezoid}
controller: {kind: snapid}
