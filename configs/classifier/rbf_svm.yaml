# One-vs-one SVM with a Gaussian (RBF) kernel behind a StandardScaler (Sec. 6.2, Fig. 10),
# gamma = 1 / (n_features * var) ("scale"); C chosen by stratified 5-fold cross-validation on the
# training part only. Fixed C instead: classifier.rbf_svm.grid=null classifier.rbf_svm.params.C=10
rbf_svm:
  kind: rbf_svm
  params:
    C: 10.0  # used where no search is possible (a class with one training trajectory)
    gamma: scale
  grid:
    C: [1.0, 10.0, 100.0, 1000.0]
  cv: 5
  scale: true
