# SNPD on the circle (Table 2), published chain: weights U[0,1) from the seed, trained by the EKF.
name: circle-snpd
robot:
  chain: published
trajectory:
  kind: circle
controller:
  kind: snpd
