# Fitted by `conn-maint calibrate --trials 300 --seeds 20 --eval-seeds 64 --study paper_calibration.journal` (300 evaluations; docs/calibration/ROUND2.md).
# The paper's literal law (config/paper.yaml) with the values the paper does not give.
dt: 0.0001
estimator:
  init: common
  lambda_init: 10.17
  k2: 1.152597
  k1: 25.183939
  gamma: 50.041601
  kp: 1.413549
  ki: 46.985405
  nu_init: 0.120662
  k3: 33.601421
control:
  lowpass: true
  kappa: 24.003584
  gain_cap: none
  uc_max: none
  below_epsilon: even
  epsilon: 0.053991
  bias_k: 1.285165
  u_max: 97.99696
formation:
  radius: 7.631899
init:
  spread: 6.278936
migration:
  vx: 13.48247
obstacles:
  x_min: 15.689489
  gain: 12.477669
  sensing_radius: 0.734937
  x_max: 45.102143
