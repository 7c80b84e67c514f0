# @package _global_
# Sec. 5.2 / Figs. 6-7 on real recordings, leave-one-out over the internal queries, AL-DMP vs DMP:
# - ROAG human reaching: the 3 shoulder angles and the elbow angle (4-D joint space), query = the
#   goal position (3-D, on a vertical board: internal queries are found in its plane); each of
#   the 7 participants alone (49 reaches) and all pooled (343).
# - ds-opt KUKA cube pick: 14 kinesthetic demonstrations, 3-D positions, query = the goal.
#   aldmp-run experiment=skill_real
#   aldmp-run experiment=skill_real skill.method=linear
defaults:
  - /skill: default
  - /dataset@skill.datasets.roag: roag
  - /dataset@skill.datasets.kuka: kuka
  - override /dataset: roag
  - override /features: []
  - override /classifier: []
  - override /peers: []
  - override /warp: none

task: skills
name: skill_real
skill:
  n_basis: 20
  n_speed_basis: 20
  datasets:
    roag:
      subsets: groups_and_pooled
    kuka:
      subsets: pooled
