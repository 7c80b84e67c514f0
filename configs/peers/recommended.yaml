# The recommended speed-invariant recognizer (aldmp_torch.recognition.recommended_classifier):
# an ensemble of arc-length-resampled MiniRocket views (whole body, most moving joint,
# body-centred joints + the centroid's path, five most moving body-centred joints + the
# centroid's path); fit picks the subset by subject-grouped cross-validation on the training
# part. Seeded by the split seed. Works on any trajectories (joint_dim: coordinates a joint).
recommended:
  _target_: aldmp_torch.recognition.recommended_classifier
  n_samples: 64
  joint_dim: 3
  select: cv
  voting: soft
  cost_tolerance: 0.01  # the cheapest subset within one point of the best out-of-fold accuracy
  calibrate: true
  cv: 5
