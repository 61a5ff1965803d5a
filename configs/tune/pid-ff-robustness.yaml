# make robustness' strong baseline: the PID with velocity feedforward, its gains tuned on the circle (held
# out: the study runs the sinusoid) under the study's three conditions, ideal, a rough floor, and the floor
# with a load, each trial scored by the worst of them over 3 seeds: a PID tuned for the plants it is judged on.
name: tune-pid-ff-robustness
base: ../paper/table2-pid.yaml
seeds: 3
set:
  duration: 20.0
  metrics.window: [5, 20]  # after the start-up transient (the start pose is ~10 cm off the circle)
  controller.feedforward: true
  output.mcap: false
conditions:
  ideal: {disturbance: []}
  floor:
    disturbance: [{kind: floor, std: [0.02, 0.02, 0.05], tau: 0.2}]
  load:
    disturbance:
      - {kind: floor, std: [0.02, 0.02, 0.05], tau: 0.2}
      - {kind: actuator, tau: 0.05, gain: [1, 1, 1, 0.8, 0.8, 0.8, 0.8, 0.8]}
aggregate: worst
objective: mean(rms)
space:
  controller.kp: {low: 0.1, high: 1000.0, log: true}  # 0.1-100 held the best on its edge
  controller.ki: {low: 1.0e-6, high: 10.0, log: true}
  controller.kd: {low: 0.0, high: 20.0}
sampler: {kind: tpe, seed: 0}
pruner: {kind: median, every: 5.0, warmup: 1}
