# Arc-length reparametrisation in front of MiniRocket: every trajectory resampled at n_samples
# points uniform in its own arc length (speed invariant by construction), 2,000 kernels.
al_minirocket:
  _target_: aldmp_torch.recognition.arc_length_classifier
  kind: minirocket
  n_samples: 64
  n_kernels: 2000
