# Fixed cross-subject protocol (MSR Action3D's authors: odd subjects train, even subjects test).
protocol: cross_subject
train_subjects: odd
test_subjects: null
seeds: [0]  # seeds only vary the classifiers' randomness here
