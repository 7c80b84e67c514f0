# Arc-length reparametrisation in front of DTW 1-NN (band 0.1 of the 64 samples).
al_dtw:
  _target_: aldmp_torch.recognition.arc_length_classifier
  kind: dtw
  n_samples: 64
  window: 0.1
