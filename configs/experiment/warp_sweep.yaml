# @package _global_
# Time-warp robustness on real data: accuracy vs the strength of a random monotone warp of the
# test trajectories (0 = original timing), per feature type and for the peers, 30 % of each
# class training (unwarped). MSR Action3D by default; LASA with `dataset=lasa`.
#   aldmp-run experiment=warp_sweep && aldmp-compare experiments=warp_sweep
defaults:
  - override /dataset: msr_action3d
  - override /features: [aldmp, dmp, bspline]
  - override /classifier: [linear_svm]
  - override /peers: [dtw_1nn, minirocket]
  - override /split: ratio
  - override /warp: strength_sweep

name: warp_sweep
split:
  ratios: [0.3]
  seeds: [0, 1, 2]
