# Arc-length reparametrisation in front of the torch 1-D CNN (seeded; device: cpu | cuda | auto).
al_cnn:
  _target_: aldmp_torch.recognition.arc_length_classifier
  kind: cnn
  n_samples: 64
  epochs: 150
  device: cpu
