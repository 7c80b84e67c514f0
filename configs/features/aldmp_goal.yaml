# The paper's AL-DMP taken literally: forcing term scaled by diag(g - y0) (eqs. 4, 23), weights
# not normalised. Compare with `features=[aldmp,aldmp_goal]`: it breaks down when a trajectory
# ends near its start in some coordinate (common on real recordings). Other parameters: the
# transformer's defaults.
aldmp_goal:
  _target_: aldmp_torch.features.ALDMPFeatures
  n_basis: 20
  scaling: goal
  normalize: none
  on_error: skip
