# conn_maint reference scenario (see docs/PARAMETERS.md for where each value comes from).
# Units: metres, seconds. Every key is optional; absent keys take these values.
robots: 5              # N (the paper: 5, studied 3..10)
seed: 0                # root seed; scenario and channel draws derive from it
duration: 5.0          # T [s] (the paper: 5 s)
dt: 0.001              # Euler step [s] (the paper: 1e-4; config/paper.yaml uses it)

radio:
  range: 16.0          # R [m] (the authors' related code)
  delta: 0.2           # a_ij(R) = delta (the authors' related code)
  period: 0.0          # [s] between radio ticks, a multiple of dt; 0: every dt (the paper)

channel:
  p_fail: 0.0          # probability a transmitted nu value is lost
  noise_var: 0.0       # eta, the variance of the additive Gaussian noise on nu
  scope: sender        # sender: one draw per sender per step (the paper); link: per receiver too

receiver:              # what a robot makes of a lost nu (the radio only flags it)
  policy: paper        # paper: upsilon* + the link's noise (seed eq. 20); hold; drop; lqe
  default_value: 1.0   # upsilon* (the paper)
  lqe_model: random_walk
  lqe_q: 100.0         # process noise intensity of the lqe filter
  lqe_r: auto          # measurement variance: auto = the channel's eta
  lqe_v0: 100.0

estimator:             # ours: no public source gives the paper's gains (docs/PARAMETERS.md)
  k1: 60.0
  k2: 4.0
  k3: 60.0
  gamma: 300.0
  kp: 30.0
  ki: 60.0
  nu_init: 1.0
  init: own            # own: z_i(0) = (nu_i, nu_i^2); common: one z, every estimate lambda_init
  lambda_init: 10.17   # the paper's first estimate (used with init: common)

control:
  lowpass: true        # the paper's "typically-real" agents, H(s) = 10/(s+10)
  lowpass_bandwidth: 10.0
  kappa: 10.0          # ours: the smallest probed gain at which connectivity control matters (docs/PARAMETERS.md)
  epsilon: 0.2         # the authors' related code uses 0.2..0.25
  gain_cap: 100.0      # cap on csch^2(lambda2_i - epsilon) (ours; none = the paper's law)
  uc_max: 50.0         # cap on |u^c| [m/s] (ours; none = the paper's law)
  below_epsilon: even  # even: the paper's law; saturate: a mitigation
  bias_k: 2.0
  u_max: 20.0          # saturation of u^d [m/s]

formation:
  radius: 8.0          # pentagon circumradius [m]: diagonals 15.2 m, just inside R
  gain: 1.0

migration:
  vx: 8.0              # crosses the obstacle region in about t = 1..4.4 s
  vy: 0.0

obstacles:
  count: 150           # the paper
  x_min: 8.0
  x_max: 32.0
  y_min: -12.0
  y_max: 12.0
  sensing_radius: 2.0
  gain: 10.0

init:
  spread: 8.0          # initial lambda2 about 4.4, as in the paper's run
  max_tries: 1000

ros:                   # the distributed system only
  step_timeout: 30.0   # [s] hang guard: a step no robot answers (or the recorder blocks) this long aborts the run
  robot_timeout: 20.0  # [s] hang guard: a live robot this late while others answered is declared failed
  startup_timeout: 60.0
  viz_every: 50        # /viz/markers every 50 steps (20 Hz of sim time at dt = 1e-3)
