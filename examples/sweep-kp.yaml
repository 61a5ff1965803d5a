# A small sweep for the Python API's examples and the quickstart notebook: the rose's PID over kp.
name: sweep-kp
base: ../configs/rose.yaml
set: {duration: 0.2}
seeds: 2
grid:
  controller.kp: [1.0, 1.5, 2.0]
