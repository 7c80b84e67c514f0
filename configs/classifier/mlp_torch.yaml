# A small MLP trained with torch (Adam), standardising inside.
mlp_torch:
  kind: mlp_torch
  params:
    hidden_layer_sizes: [64]
    alpha: 1.0e-4
    learning_rate: 1.0e-3
    max_iter: 200
    device: cpu  # or cuda
  grid: null
  cv: 5
  scale: true
