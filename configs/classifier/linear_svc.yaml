# scikit-learn's LinearSVC (liblinear, one-vs-rest, squared hinge) behind a StandardScaler:
# a linear SVM that scales far better than SVC(kernel="linear") past ~10^4 trajectories.
# C is chosen by stratified cross-validation on the training part, as for linear_svm.
linear_svc:
  _target_: sklearn.svm.LinearSVC
  params:
    C: 1.0
    max_iter: 5000
  grid:
    C: [0.01, 0.1, 1.0, 10.0]
  cv: 5
  scale: true
