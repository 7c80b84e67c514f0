# @package _global_
# Which feature settings hold up on real recordings: the shipped AL-DMP / DMP settings against
# the paper's literal diag(g - y0) scaling (aldmp_goal, dmp_goal), AL-DMP with shape descriptors
# (aldmp_extra) and B-splines, linear and RBF SVMs, original and randomly re-timed test sets.
#   aldmp-run experiment=feature_variants                          (MSR Action3D)
#   aldmp-run -m experiment=feature_variants dataset=msr_action3d,lasa
#   aldmp-compare experiments=feature_variants
defaults:
  - override /dataset: msr_action3d
  - override /features: [aldmp, aldmp_goal, aldmp_extra, dmp, dmp_goal, bspline]
  - override /classifier: [linear_svm, rbf_svm]
  - override /peers: []
  - override /split: ratio
  - override /warp: random

name: feature_variants
split:
  ratios: [0.2, 0.5]
  seeds: [0, 1, 2]
