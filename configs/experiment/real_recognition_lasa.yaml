# @package _global_
# real_recognition on LASA handwriting (30 shapes x 7 demos, 2-D; no subjects: half of each
# class trains, 3 seeds): aldmp-run experiment=real_recognition_lasa
defaults:
  - real_recognition
  - override /dataset: lasa
  - override /split: ratio

name: real_recognition_lasa
split:
  ratios: [0.5]
  seeds: [0, 1, 2]
peers:
  recommended:
    joint_dim: 2
  dtw_1nn:
    resample: 200  # DTW is quadratic in the length: 1000 -> 200 samples
