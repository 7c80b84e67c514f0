# The paper's nonlinear temporal scaling of the test set (Sec. 6.1): speed times
# 2(t+1)e^{(t+1)^2-2}, t in seconds. Classifiers are trained on unwarped data only.
tests:
  warped:
    _target_: aldmp_torch.datasets.warps.warp_set
    warp: paper
sweep: null
