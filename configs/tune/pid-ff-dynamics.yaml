# make dynamics' strong baseline: the PID with velocity feedforward, its gains tuned on the circle under
# the dynamics plant (MuJoCo, gravity, the rated torque limits, the default servos) with no payload and
# with 1 kg at the tool point, scored by the worse of the two: a PID tuned for the plant it is judged on,
# across the payloads it is judged at. Evaluated on the rose (held out).
name: tune-pid-ff-dynamics
base: ../paper/table2-pid.yaml
seeds: 1
set:
  metrics.window: [5, 60]  # after the start-up transient (the start pose is ~10 cm off the path)
  controller.feedforward: true
  output.mcap: false
  dynamics: {kind: mujoco}
conditions:
  no-payload: {dynamics.payload.mass: 0.0}
  1kg: {dynamics.payload.mass: 1.0}
aggregate: worst
objective: mean(rms)
space:
  controller.kp: {low: 0.5, high: 50.0, log: true}  # 40 trials over 0.1-100: every kp above 32 diverged
  controller.ki: {low: 1.0e-6, high: 1.0, log: true}
  controller.kd: {low: 0.0, high: 20.0}
sampler: {kind: tpe, seed: 0}
pruner: {kind: median, every: 10.0, warmup: 1}
