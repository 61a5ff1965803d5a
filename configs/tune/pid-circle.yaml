# Study 2: the PID's gains (shared by the three axes, per sample as in Eq. 28-30) tuned on the same
# circle under the same conditions as SNPD's (the worst of the ideal plant, a 0.1 s actuator lag and,
# from make studies, the identified real youBot): is SNPD's advantage over PID (Tables 2-3) still there
# against a tuned PID?
name: tune-pid
base: ../paper/table2-pid.yaml
seeds: 1
set: {metrics.window: [5, 60]}  # after the start-up transient (the start pose is ~10 cm off the path)
conditions:
  ideal: {disturbance: []}
  lag:
    disturbance: [{kind: actuator, tau: 0.1}]
aggregate: worst
objective: mean(rms)
space:
  controller.kp: {low: 0.1, high: 100.0, log: true}
  controller.ki: {low: 1.0e-6, high: 1.0e4, log: true}  # 0.1, then 30, held the best on their edges: it grows to the stability limit
  controller.kd: {low: 0.0, high: 20.0}
sampler: {kind: tpe, seed: 0}
pruner: {kind: median, every: 10.0, warmup: 1}
