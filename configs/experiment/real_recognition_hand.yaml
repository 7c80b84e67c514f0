# @package _global_
# real_recognition on the acting hand only (joint 12, 3-D): aldmp-run experiment=real_recognition_hand
defaults:
  - real_recognition
  - override /dataset: msr_action3d

name: real_recognition_hand
