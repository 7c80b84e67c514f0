# Cubic B-spline control points over normalised time. See aldmp_torch.features.BSplineFeatures.
bspline:
  _target_: aldmp_torch.features.BSplineFeatures
  n_basis: 20               # control points per dimension
  degree: 3
  n_resample: null
  regularization: 1.0e-08
  min_samples: 3            # trajectories with fewer samples are reported as invalid
  normalize: none           # none | translation | length | translation+length
  extra: []                 # duration, length
  smoothing: 0.0
  dtype: float32
  device: cpu
  on_error: skip
