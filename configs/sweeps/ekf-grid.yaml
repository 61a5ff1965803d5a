# How sensitive is SNPD's EKF to Q and eta? 3 x 3 points, SNPD and MNPD, 5 seeds each, 20 s of the circle.
name: ekf-grid
base: ../circle-snpd.yaml
set: {duration: 20}
seeds: 5
grid:
  controller.ekf.q: [0.01, 0.1, 1.0]
  controller.ekf.eta: [0.1, 0.2, 0.4]
variants:
  snpd: {}
  mnpd: {controller: {kind: mnpd}}
