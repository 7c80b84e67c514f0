# Multinomial logistic regression trained with torch (L-BFGS), standardising inside.
logreg_torch:
  kind: logreg_torch
  params:
    alpha: 1.0e-4
    max_iter: 200
    device: cpu  # or cuda
  grid: null  # e.g. {alpha: [1.0e-4, 1.0e-2, 1.0]}
  cv: 5
  scale: true
