# The paper's literal setting (Battagello & Ribeiro, arXiv 1412.0055): its law as written, no caps,
# its 10 kHz step, one common first estimate. Keys not set here take config/default.yaml's values,
# which the paper does not give (gains, geometry; docs/PARAMETERS.md says where each comes from).
dt: 0.0001             # the paper samples at 10 kHz

estimator:
  init: common         # the paper's trace starts with one estimate for every robot...
  lambda_init: 10.17   # ...about 10.17 at t = 0

control:
  lowpass: true        # "typically-real" agents, H(s) = 10/(s+10)
  kappa: 1.0           # eq. 9 has no gain on u^c = csch^2(lambda2 - eps) d lambda2~/dp_i; eq. 11's
                       # gamma_i must equal it for -L_bar p (eq. 12) to be u^c, so kappa = gamma_i = 1
  gain_cap: none       # no cap on csch^2 (the paper's u^c peaks near 3069)
  uc_max: none         # no cap on |u^c|
  below_epsilon: even  # csch^2 as is below epsilon
