# Simulated action-recognition set of the paper (Sec. 6.1, Fig. 8): 5 classes x 161 planar
# reaches of the 2-DOF arm, in joint space. Other parameters: see
# aldmp_torch.datasets.simulated.make_recognition_set.
name: sim_recognition
loader:
  _target_: aldmp_torch.datasets.simulated.make_recognition_set
  n_per_class: 161
  n_classes: 5
  seed: 0
  duration: 1.0
  rate: 100.0
