# Fitted by `conn-maint calibrate --trials 25 --seeds 20 --eval-seeds 64 --study own_cmaes.journal --readings own --sampler cmaes` (25 evaluations; docs/calibration/ROUND3_OWN_CMAES.md; not a preset).
# The paper's literal law (config/paper.yaml) with the values the paper does not give.
dt: 0.0001
estimator:
  init: common
  lambda_init: 10.17
  k2: 4.647288
  gamma: 88.403528
  kp: 1.243977
  ki: 4.684333
  nu_init: 0.119553
  k3: 115.893297
  k1: 11.284533
control:
  lowpass: true
  kappa: 2.956271
  gain_cap: none
  uc_max: none
  below_epsilon: even
  epsilon: 0.113105
  bias_k: 2.252835
  u_max: 31.667728
formation:
  radius: 6.205108
init:
  spread: 7.330016
migration:
  vx: 10.912056
obstacles:
  x_min: 18.493217
  gain: 4.834476
  sensing_radius: 0.832168
  x_max: 47.685528
receiver:
  estimator_input: own
