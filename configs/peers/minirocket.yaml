# MiniRocket random convolutional kernels + ridge classifier on the raw trajectories (needs aeon).
# Seeded by the split seed.
minirocket:
  _target_: aldmp_torch.recognition.peers.MiniRocketClassifier
  n_kernels: 10000
  ragged: resample   # bring trajectories to one length by resampling in time
  normalize: start
  n_jobs: 1
