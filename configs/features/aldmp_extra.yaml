# AL-DMP weights plus speed-invariant shape descriptors: the path length L and the displacement
# g - y0 (both unchanged by re-timing). Other parameters: those of features/aldmp.yaml defaults.
aldmp_extra:
  _target_: aldmp_torch.features.ALDMPFeatures
  n_basis: 20
  extra: [length, displacement]
  on_error: skip
