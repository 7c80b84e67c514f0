# @package _global_
# The Fig. 10 protocol of paper_real on a second real set: LASA handwriting (30 shapes x 7
# demonstrations, 2-D, 1000 samples each). With 7 demos a class, 10 % and 20 % both train on 1
# demonstration per class (round(0.7) = round(1.4) = 1, at least one a class).
defaults:
  - paper_real
  - override /dataset: lasa

name: paper_real_lasa
peers:
  dtw_1nn:
    resample: 200  # DTW is quadratic in the length: 1000 -> 200 samples keeps the run in minutes
