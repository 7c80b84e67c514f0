# Leave-subjects-out: for each seed, `n_test_subjects` subjects drawn at random are tested on,
# the others train (or give test_subjects explicitly). Needs a data set with groups (subjects).
protocol: subjects
n_test_subjects: 1
test_subjects: null
seeds: [0, 1, 2]
