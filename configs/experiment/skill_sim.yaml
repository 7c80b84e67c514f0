# @package _global_
# Sec. 5.1 / Figs. 3-4: 100 simulated reaches of the 4-DOF arm through one via point at half the
# arc length, re-timed by random monotone warps (the via point is passed at different times);
# query = the 2-D goal on the table. Leave-one-out over the internal queries: AL-DMP vs DMP
# generalization by locally weighted regression (N = M = 20, tricube kernel, automatic bandwidth),
# MSE along arc length (eq. 46) and the distance of each generalized hand path from the via point.
#   aldmp-run experiment=skill_sim
#   aldmp-run experiment=skill_sim skill.method=linear      (local-linear regression)
defaults:
  - /skill: default
  - override /dataset: sim_skill
  - override /features: []
  - override /classifier: []
  - override /peers: []
  - override /warp: none

task: skills
name: skill_sim
skill:
  n_basis: 20
  n_speed_basis: 20
  subsets: pooled
