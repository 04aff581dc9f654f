# Fitted by `conn-maint calibrate --trials 29 --seeds 20 --eval-seeds 64 --study own_tpe.journal --readings own` (29 evaluations; docs/calibration/ROUND3_OWN_TPE.md; not a preset).
# The paper's literal law (config/paper.yaml) with the values the paper does not give.
dt: 0.0001
estimator:
  init: common
  lambda_init: 10.17
  k2: 29.828276
  gamma: 142.26573
  kp: 24.850416
  ki: 1.069629
  nu_init: 1.700568
  k3: 917.246162
  k1: 71.663015
control:
  lowpass: true
  kappa: 0.152518
  gain_cap: none
  uc_max: none
  below_epsilon: even
  epsilon: 0.061574
  bias_k: 2.2518
  u_max: 32.225264
formation:
  radius: 7.623458
init:
  spread: 10.162633
migration:
  vx: 8.282533
obstacles:
  x_min: 7.728253
  gain: 4.712576
  sensing_radius: 1.706762
  x_max: 25.271494
receiver:
  estimator_input: own
