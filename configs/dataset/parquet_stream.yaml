# A long-format Parquet file or folder (docs/data_format.md) streamed in batches of whole
# trajectories: features are extracted batch by batch (also on each warped copy of the batch),
# so the run's memory is bounded by the feature matrices, not by the samples.
#   aldmp-run dataset=parquet_stream dataset.loader.path=/data/set.parquet peers=[]
# The same rules as dataset=csv (load_long): see aldmp_torch/datasets/streaming.py. Peers on raw
# trajectories and latency=true need the samples: use dataset=csv for them.
name: parquet_stream
loader:
  _target_: aldmp_torch.datasets.streaming.ParquetTrajectorySource
  path: null
  coords: null
  id_column: trajectory_id
  time_column: t
  label_column: label
  group_column: subject
  batch_trajectories: 4096
  on_error: raise           # raise | skip (bad trajectories left out, one warning)
