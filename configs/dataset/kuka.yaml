# ds-opt KUKA kinesthetic demonstrations; query = goal (end point, m).
name: kuka
loader:
  _target_: aldmp_torch.datasets.kuka.load_kuka
  path: null
  files: [3D-cube-pick.mat]
  dt: null
  default_dt: 0.01
  on_error: raise
