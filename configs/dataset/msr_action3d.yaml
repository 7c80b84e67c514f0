# MSR Action3D Kinect skeletons, 20 actions x 10 subjects. Joint 12 (0-based) is the acting
# hand (verified by path length over the one-arm actions a01-a09). cvpr12_only keeps the 557
# sequences the data set's authors listed as clean (the full 567 include one without any
# tracked frame, which on_error=raise would reject).
name: msr_action3d
loader:
  _target_: aldmp_torch.datasets.msr_action3d.load_msr_action3d
  path: null
  joints: [12]
  actions: null
  subjects: null
  cvpr12_only: true
  fps: 15.0
  label_names: false
  lost_frames: interpolate
  on_error: raise
