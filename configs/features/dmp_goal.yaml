# Standard DMP weights with the paper's diag(g - y0) scaling (eq. 4), not normalised; compare
# with `features=[dmp,dmp_goal]`. Other parameters: the transformer's defaults.
dmp_goal:
  _target_: aldmp_torch.features.DMPFeatures
  n_basis: 20
  scaling: goal
  normalize: none
  on_error: skip
