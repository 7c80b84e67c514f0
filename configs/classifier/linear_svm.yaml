# One-vs-one SVM with a linear kernel behind a StandardScaler (the paper's Sec. 6 classifier).
linear_svm:
  kind: linear_svm
  params:
    C: 1.0
  grid: null  # e.g. {C: [0.01, 0.1, 1, 10, 100]}: stratified CV on the training part only
  cv: 5
  scale: true
