# @package _global_
# Speed-invariant recognition on real recordings (issue 12): MSR Action3D cross-subject (odd
# subjects train, even test; the data set's standard protocol), all 20 joints as one 60-D path.
# AL-DMP, DMP and B-spline features + RBF SVM (C by subject-grouped inner folds), the peers
# DTW 1-NN and MiniRocket on raw trajectories, and the arc-length recognizers (MiniRocket, DTW,
# 1-D CNN, the recommended ensemble), on the original test set, the same test set resampled by
# the warps' interpolant ("resampled", the fair reference) and re-timed copies (faster, slower,
# a pause, random warps of three strengths). Cost: fit time, time per trajectory in a batch,
# single-call latency (latency: true).
#   aldmp-run experiment=real_recognition && aldmp-compare experiments=real_recognition
#   the acting hand only: aldmp-run experiment=real_recognition_hand
#   LASA handwriting:     aldmp-run experiment=real_recognition_lasa
defaults:
  - override /dataset: msr_action3d_all
  - override /features: [aldmp, dmp, bspline]
  - override /classifier: [rbf_svm]
  - override /peers: [dtw_1nn, minirocket, al_minirocket, al_dtw, al_cnn, recommended]
  - override /split: cross_subject
  - override /warp: recognition

name: real_recognition
latency: true
features:
  aldmp:
    n_basis: 15
    # chosen by subject-grouped CV on the training subjects (scripts/select_aldmp_weights.py,
    # reports/aldmp_weights.md): the noise-averaging estimator and smoothing along arc length
    # raise the CV accuracy on MSR all joints, the hand and LASA (default estimator: 66.5 -> 69.7,
    # 60.2 -> 66.9, 89-93 -> 94 %)
    interpolation: penalized
    spline_bandwidth: 0.02
    smoothing: 1.0
  dmp:
    n_basis: 15
  bspline:
    n_basis: 15
