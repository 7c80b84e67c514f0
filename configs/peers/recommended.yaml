# The recommended speed-invariant recognizer (aldmp_torch.recognition.recommended_classifier):
# an ensemble of eight arc-length-resampled MiniRocket views (whole body, most moving joint,
# body-centred joints + the centroid's path, five most moving body-centred joints + the
# centroid's path; each as positions and as unit tangents along the arc length), scores summed.
# Chosen by nested subject-grouped cross-validation on the training subjects only
# (scripts/select_recognizer.py). Seeded by the split seed. Works on any trajectories
# (joint_dim: coordinates a joint).
recommended:
  _target_: aldmp_torch.recognition.recommended_classifier
  n_samples: 64
  joint_dim: 3
  select: all          # every view; cv: the subset with the best out-of-fold accuracy
  voting: soft
  cost_tolerance: 0.01  # with select: cv, the cheapest subset within one point of the best
  calibrate: true      # softmax temperature on subject-grouped out-of-fold scores
  cv: 5
