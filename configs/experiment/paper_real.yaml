# @package _global_
# Sec. 6.2 / Fig. 10 on real recordings: MSR Action3D acting-hand trajectories (joint 12, 3-D,
# N = 20: 60 dimensions), 10-50 % of each class trains linear and Gaussian (RBF) SVMs on AL-DMP,
# DMP and B-spline features; 5 seeds (mean and spread). Peers on the same splits: 1-NN DTW and
# MiniRocket on the raw trajectories. A second test set re-times every test trajectory by a
# random monotone warp (training stays unwarped).
#   aldmp-run experiment=paper_real && aldmp-compare experiments=paper_real
#   LASA instead: aldmp-run experiment=paper_real_lasa
defaults:
  - override /dataset: msr_action3d
  - override /features: [aldmp, dmp, bspline]
  - override /classifier: [linear_svm, rbf_svm]
  - override /peers: [dtw_1nn, minirocket]
  - override /split: ratio
  - override /warp: random

name: paper_real
features:
  aldmp:
    n_basis: 20
  dmp:
    n_basis: 20
  bspline:
    n_basis: 20
split:
  ratios: [0.1, 0.2, 0.3, 0.4, 0.5]
  seeds: [0, 1, 2, 3, 4]
