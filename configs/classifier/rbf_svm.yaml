# One-vs-one SVM with a Gaussian (RBF) kernel behind a StandardScaler (Sec. 6.2, Fig. 10).
rbf_svm:
  kind: rbf_svm
  params:
    C: 10.0
    gamma: scale
  grid: null  # e.g. {C: [1, 10, 100], gamma: [scale, 0.01, 0.1]}
  cv: 5
  scale: true
