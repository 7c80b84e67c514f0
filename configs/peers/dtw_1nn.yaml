# 1-nearest neighbour under dynamic time warping on the raw trajectories (needs tslearn).
dtw_1nn:
  _target_: aldmp_torch.recognition.peers.DTW1NNClassifier
  window: 0.2        # Sakoe-Chiba band, fraction of the longest trajectory (null: none)
  resample: null     # resample every trajectory to this many samples first (faster)
  normalize: start   # translate every trajectory to start at the origin
  n_jobs: null
