# Re-timed test sets of the real_recognition experiment: several warp families and strengths.
# reference: the unwarped test set sampled by the warps' own cubic interpolant half a step off
# the samples (test set "resampled"): on noisy Kinect data that interpolation low-passes the
# noise, so warped test sets are compared with this one, not with the raw original (issue 12).
reference:
  _target_: aldmp_torch.datasets.warps.warp_set
  warp: resample
  shift: 0.5
tests:
  warped_fast:      # twice as fast
    _target_: aldmp_torch.datasets.warps.warp_set
    warp: speed_up
    factor: 2.0
  warped_slow:      # half as fast
    _target_: aldmp_torch.datasets.warps.warp_set
    warp: speed_up
    factor: 0.5
  warped_pause:     # a 1 s stop half way along the path
    _target_: aldmp_torch.datasets.warps.warp_set
    warp: pause
    duration: 1.0
    at: 0.5
sweep:
  _target_: aldmp_torch.datasets.warps.warp_set
  warp: random
  seed: 0
  strengths: [0.5, 1.0, 2.0]
