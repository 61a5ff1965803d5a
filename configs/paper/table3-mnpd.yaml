# Table3: rose trajectory in simulation, mnpd, on the chain of the authors' code (it made the published numbers).
name: table3-mnpd
seed: 0
duration: 60.0
dt: 0.001
robot:
  chain: published
trajectory:
  kind: rose
controller:
  kind: mnpd
