# One-vs-one SVM with a linear kernel behind a StandardScaler (the paper's Sec. 6 classifier).
# C is chosen by stratified 5-fold cross-validation on the training part only (folds reduced to
# the smallest class count; no search when a class has a single training trajectory).
# Fixed C instead: classifier.linear_svm.grid=null classifier.linear_svm.params.C=1.0
linear_svm:
  kind: linear_svm
  params:
    C: 1.0  # used where no search is possible (a class with one training trajectory)
  grid:
    C: [0.01, 0.1, 1.0, 10.0, 100.0]
  cv: 5
  scale: true
