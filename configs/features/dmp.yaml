# Standard DMP forcing-term weights over time (eqs. 1-4, tau = duration).
# See aldmp_torch.features.DMPFeatures.
dmp:
  _target_: aldmp_torch.features.DMPFeatures
  n_basis: 20
  alpha_z: 48.0
  beta_z: null
  alpha_x: 2.0
  scaling: length           # length | goal (the paper's diag(g - y0)) | none
  n_resample: null
  regularization: 1.0e-08
  min_samples: 3            # trajectories with fewer samples are reported as invalid
  normalize: none           # none | translation | length | translation+length
  extra: []                 # length, duration, start, goal, displacement
  smoothing: 0.0
  dtype: float32
  device: cpu
  on_error: skip
