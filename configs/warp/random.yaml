# A seeded random monotone time warp of every test trajectory (same path, different timing).
# strength 0 is the identity; each trajectory's warp depends only on (seed, trajectory id).
tests:
  warped:
    _target_: aldmp_torch.datasets.warps.warp_set
    warp: random
    strength: 1.0
    seed: 0
sweep: null
