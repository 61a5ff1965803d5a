# Study 3: the PID with velocity feedforward, the strong baseline, its gains tuned on the same circle under
# the ideal plant, a 0.1 s actuator lag and, from make studies, the identified real youBot (the worst
# scores a trial): is SNPD's advantage over the PID still there against a PID that is given the
# reference's velocity and tuned for the plants it meets?
name: tune-pid-ff
base: ../paper/table2-pid.yaml
seeds: 1
set:
  metrics.window: [5, 60]  # after the start-up transient (the start pose is ~10 cm off the path)
  controller.feedforward: true
conditions:
  ideal: {disturbance: []}
  lag:
    disturbance: [{kind: actuator, tau: 0.1}]
aggregate: worst
objective: mean(rms)
space:
  controller.kp: {low: 0.1, high: 1000.0, log: true}
  controller.ki: {low: 1.0e-6, high: 1.0e4, log: true}
  controller.kd: {low: 0.0, high: 20.0}
sampler: {kind: tpe, seed: 0}
pruner: {kind: median, every: 10.0, warmup: 1}
