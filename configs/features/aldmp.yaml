# AL-DMP forcing-term weights (Sec. 2-3, eqs. 20-24): invariant to the speed of execution.
# d * n_basis features (+ extra descriptors). See aldmp_torch.features.ALDMPFeatures.
aldmp:
  _target_: aldmp_torch.features.ALDMPFeatures
  n_basis: 20               # N basis functions per dimension
  n_speed_basis: 20         # M basis functions of the speed profile (extra: [speed])
  alpha_z: 48.0
  beta_z: null              # null: alpha_z / 4
  alpha_x: 2.0
  scaling: length           # length | goal (the paper's diag(g - y0), eq. 4) | none
  method: uniform           # uniform (resample in arc length) | adaptive (eq. 20)
  delta: 0.01               # arc-length step of eq. 20, fraction of L (adaptive)
  n_resample: null          # samples along s for the uniform method (null: max(100, 5N, 5M))
  interpolation: spline     # spline (C2 cubic) | hermite (C1, local) | penalized (least squares, averages noise)
  spline_intervals: null    # penalized: knot intervals over s / L (null: resample size / 2)
  spline_bandwidth: 0.02    # penalized: smoothing bandwidth, fraction of L (penalty = bandwidth^4; kept by grouped CV, reports/aldmp_weights.md)
  min_step: null            # thinning step, fraction of L (null: half the resampling step; 0: off)
  regularization: 1.0e-08   # relative ridge term of the least-squares fit
  stationary_threshold: 0.03  # chords shorter than this x mean chord are stationary (skipped)
  min_samples: 3            # trajectories with fewer moving samples are reported as invalid
  normalize: none           # none | translation | length | translation+length
  extra: []                 # appended descriptors: speed, length, duration, start, goal, displacement
  smoothing: 0.0            # Gaussian smoothing of the input along arc length, sigma in % of L
  dtype: float32            # float32 | float64
  device: cpu               # cpu | cuda
  backend: auto             # auto (fused numba kernel on CPUs, torch elsewhere) | torch | numba
  on_error: skip            # skip: a trajectory that cannot be fitted gives a NaN row (reported); raise
