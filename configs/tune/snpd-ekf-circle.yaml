# Study 1: SNPD's EKF settings (the paper found them by hand) tuned on the circle of Table 2, 60 s,
# each condition's objective averaged over 5 seeds, a trial scored by the worst of the ideal plant and a
# 0.1 s actuator lag (make studies adds the identified real youBot, `--condition real=plant.yaml`, where
# the authors' logs are); then checked on the rose (held out) by make studies.
name: tune-snpd-ekf
base: ../circle-snpd.yaml
seeds: 5
set: {metrics.window: [5, 60]}  # after the start-up transient (the start pose is ~10 cm off the path)
conditions:
  ideal: {disturbance: []}
  lag:
    disturbance: [{kind: actuator, tau: 0.1}]
aggregate: worst
objective: mean(rms)
space:
  controller.ekf.q: {low: 1.0e-4, high: 10.0, log: true}
  controller.ekf.r: {low: 1.0e-8, high: 1.0e-1, log: true}  # 1e-5 held the best on its edge
  controller.ekf.eta: {low: 0.01, high: 20.0, log: true}  # so did 2
  controller.ekf.p0: {low: 0.01, high: 1.0e4, log: true}  # and 100
sampler: {kind: tpe, seed: 0}
pruner: {kind: median, every: 10.0, warmup: 1}
