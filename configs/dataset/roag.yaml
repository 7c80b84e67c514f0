# ROAG human reaching, 7 participants x 49 goals; query = goal position (m).
# rate is assumed (not stated by the publishers), see aldmp_torch/datasets/roag.py.
name: roag
loader:
  _target_: aldmp_torch.datasets.roag.load_roag
  path: null
  space: joints
  radians: true
  meters: true
  rate: 100.0
  participants: null
  on_error: raise
