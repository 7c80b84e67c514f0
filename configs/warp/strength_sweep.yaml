# Robustness: one warped test set per strength of a random monotone warp (test sets named
# warped<strength>); accuracy vs strength is plotted by aldmp-compare.
tests: {}
sweep:
  _target_: aldmp_torch.datasets.warps.warp_set
  warp: random
  seed: 0
  strengths: [0.0, 0.25, 0.5, 1.0, 1.5, 2.0]
