# Simulated skill-learning set of the paper (Sec. 5.1): 100 reaches of the 4-DOF arm through
# one via point at half the arc length, re-timed by random warps; queries are the 2-D goals.
# Other parameters: see aldmp_torch.datasets.simulated.make_skill_set.
name: sim_skill
loader:
  _target_: aldmp_torch.datasets.simulated.make_skill_set
  n: 100
  seed: 0
  duration: 1.0
  rate: 100.0
  warp_strength: 0.5
