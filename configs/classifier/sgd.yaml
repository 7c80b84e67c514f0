# A linear SVM trained by stochastic gradient descent (scikit-learn's SGDClassifier, hinge loss,
# one-vs-rest) behind a StandardScaler: linear in the number of trajectories, the pick past
# ~10^4 training trajectories (README "Scaling out"). Any scikit-learn-compatible classifier
# works the same way: `_target_` is its class, `params` and `grid` its parameters.
sgd:
  _target_: sklearn.linear_model.SGDClassifier
  params:
    loss: hinge
    alpha: 1.0e-4
    max_iter: 1000
    tol: 1.0e-3
  grid:
    alpha: [1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2]
  cv: 5
  scale: true
