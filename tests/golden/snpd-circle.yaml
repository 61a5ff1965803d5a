name: golden-snpd-circle
seed: 3
duration: 2.0
robot: {chain: published}
trajectory: {kind: circle}
controller: {kind: snpd}
