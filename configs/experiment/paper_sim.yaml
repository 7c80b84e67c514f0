# @package _global_
# Sec. 6.1 / Fig. 9: the 805 simulated joint-space reaches (5 classes x 161), 20 % of the data
# trains a linear one-vs-one SVM on AL-DMP / DMP / B-spline features (N = 20, 2 joints: 40
# dimensions); tested on the original and on the time-warped test set (the paper's warp, speed
# times 2(t+1)e^{(t+1)^2-2}); the classifiers never see warped data.
#   aldmp-run experiment=paper_sim && aldmp-compare experiments=paper_sim
defaults:
  - override /dataset: sim_recognition
  - override /features: [aldmp, dmp, bspline]
  - override /classifier: [linear_svm]
  - override /peers: []
  - override /split: ratio
  - override /warp: paper

name: paper_sim
features:
  aldmp:
    n_basis: 20
  dmp:
    n_basis: 20
  bspline:
    n_basis: 20
split:
  ratios: [0.2]
  seeds: [0, 1, 2, 3, 4]
