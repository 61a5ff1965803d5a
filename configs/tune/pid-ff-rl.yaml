# make rl's strong baseline: the PID with velocity feedforward, its gains tuned by the study on the rose
# (the trajectory the policies train on: the same information PPO gets) under the study's plant, the
# identified real youBot's where the authors' logs are (`tune --condition real=plant.yaml`), else the ideal
# plant. The tuned gains drive both the PID-ff baseline and the PPO + PID-ff residual's base
# (examples/rl/study.py --pid-ff best.yaml).
name: tune-pid-ff-rl
base: ../rose.yaml
seeds: 1
set:
  metrics.window: [5, 60]  # after the start-up transient, as the study's evaluation measures
  controller.feedforward: true
  output.mcap: false
objective: mean(rms)
space:
  controller.kp: {low: 0.1, high: 1000.0, log: true}
  controller.ki: {low: 1.0e-6, high: 10.0, log: true}
  controller.kd: {low: 0.0, high: 20.0}
sampler: {kind: tpe, seed: 0}
pruner: {kind: median, every: 10.0, warmup: 1}
