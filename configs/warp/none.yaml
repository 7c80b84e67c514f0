# No warped test set: evaluate on the original test set only.
tests: {}
sweep: null
