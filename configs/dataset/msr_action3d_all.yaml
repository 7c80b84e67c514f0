# MSR Action3D, all 20 Kinect joints as one 60-dimensional path (the choice for recognition;
# issue 12). Same sequences as dataset=msr_action3d (the 557 clean ones). Body-centred
# coordinates without a skeleton layout: dataset.loader.centre=centroid (or a joint index),
# scale=true, keep_root=true.
name: msr_action3d_all
loader:
  _target_: aldmp_torch.datasets.msr_action3d.load_msr_action3d
  path: null
  joints: all
  actions: null
  subjects: null
  cvpr12_only: true
  fps: 15.0
  label_names: false
  lost_frames: interpolate
  on_error: raise
  centre: null
  scale: false
  keep_root: false
