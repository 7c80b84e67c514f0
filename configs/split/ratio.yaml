# Stratified per class: round(ratio * n_class) trajectories of each class train (at least one),
# the rest test. For one seed, a smaller ratio's training set is nested in a larger one's.
protocol: ratio
ratios: [0.2]
seeds: [0]
on_singleton: raise  # a class with one trajectory: raise | train | drop
