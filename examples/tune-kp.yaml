# A small tuning study for the Python API's examples and the quickstart notebook.
name: tune-kp
base: ../configs/rose.yaml
set: {duration: 0.2}
seeds: 1
space:
  controller.kp: {low: 0.5, high: 3.0}
sampler: {kind: random, seed: 0}
