# Franka Panda co-manipulation, one symbol traced 6 times (1 kHz, downsampled to 100 Hz).
name: panda
loader:
  _target_: aldmp_torch.datasets.panda.load_panda
  path: null
  downsample: 10
  coords: [x, y, z]
  pause_threshold: 0.1
  on_error: raise
