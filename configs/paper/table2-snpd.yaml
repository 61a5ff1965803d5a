# Table2: circle trajectory in simulation, snpd, on the chain of the authors' code (it made the published numbers).
name: table2-snpd
seed: 0
duration: 60.0
dt: 0.001
robot:
  chain: published
trajectory:
  kind: circle
controller:
  kind: snpd
