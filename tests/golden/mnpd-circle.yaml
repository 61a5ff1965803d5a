name: golden-mnpd-circle
seed: 1
duration: 1.0
trajectory: {kind: circle}
controller: {kind: mnpd, hidden: 4}
