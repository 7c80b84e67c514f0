# A tiny simulated recognition set for tests and smoke runs: 3 classes x 6 planar reaches of the
# 2-DOF arm (joint space, 50 Hz). Generated in a few seconds, no files needed.
name: tiny
loader:
  _target_: aldmp_torch.datasets.simulated.make_recognition_set
  n_per_class: 6
  n_classes: 3
  seed: 0
  rate: 50.0
  space: joint
