# Fitted by `conn-maint calibrate --trials 300 --seeds 20 --eval-seeds 64 --study round3.journal` (300 evaluations; docs/CALIBRATION.md; the journal is docs/calibration/round3.journal).
# The paper's literal law (config/paper.yaml) with the values the paper does not give.
dt: 0.0001
estimator:
  init: common
  lambda_init: 10.17
  k2: 1.999574
  gamma: 66.114517
  kp: 1.966024
  ki: 39.756012
  nu_init: 0.10732
  k3: 51.35152
  k1: 31.667558
control:
  lowpass: true
  kappa: 25.07542
  gain_cap: none
  uc_max: none
  below_epsilon: even
  epsilon: 0.059983
  bias_k: 1.291535
  u_max: 87.423295
formation:
  radius: 7.7475
init:
  spread: 6.58333
migration:
  vx: 13.546913
obstacles:
  x_min: 16.125721
  gain: 13.020251
  sensing_radius: 0.643139
  x_max: 43.958369
receiver:
  estimator_input: gradient_noise
