# Study 1: SNPD's EKF settings (the paper found them by hand) tuned on the circle of Table 2, 60 s,
# the objective averaged over 5 seeds; then checked on the rose (held out) by make studies.
name: tune-snpd-ekf
base: ../circle-snpd.yaml
seeds: 5
set: {metrics.window: [5, 60]}  # after the start-up transient (the start pose is ~10 cm off the path)
objective: mean(rms)
space:
  controller.ekf.q: {low: 1.0e-4, high: 10.0, log: true}
  controller.ekf.r: {low: 1.0e-8, high: 1.0e-1, log: true}  # 1e-5 held the best on its edge
  controller.ekf.eta: {low: 0.01, high: 20.0, log: true}  # so did 2
  controller.ekf.p0: {low: 0.01, high: 1.0e4, log: true}  # and 100
sampler: {kind: tpe, seed: 0}
pruner: {kind: median, every: 10.0, warmup: 1}
