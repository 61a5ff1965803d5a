# The rose curve tracked by PID on a Franka Panda arm on an omnidirectional base (neuralpd/robots/panda_omni.urdf):
# 10 joints (base x, y, yaw and the Panda's seven), Pinocchio kinematics, the youBot's null-space term.
name: panda-omni-rose-pid
robot:
  model: urdf
  path: panda_omni
  q0: [0, 0, 0, 0.06, -0.27, 0.07, -2.53, 0.05, 1.9, 0.79]
trajectory:
  kind: rose
controller:
  kind: pid
