# Any data set in the long format (docs/data_format.md); path null loads the example file
# data/example_trajectories.csv. Override path=... for your own CSV/Parquet file or folder.
name: csv
loader:
  _target_: aldmp_torch.datasets.generic.load_long
  path: null
  coords: null
  id_column: trajectory_id
  time_column: t
  label_column: label
  group_column: subject
  query_columns: auto
  on_error: raise
