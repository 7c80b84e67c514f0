# Hydra's own settings for `aldmp-run` (package `hydra`).
defaults:
  - override job_logging: quiet

run:
  dir: outputs/${name}/${now:%Y-%m-%d_%H-%M-%S}_${aldmp.unique:}  # unique per process
sweep:
  dir: outputs/multirun/${name}/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false  # relative paths (data, sqlite:///mlflow.db) stay relative to where you run
  config:
    override_dirname:
      kv_sep: "="
      item_sep: ","
      exclude_keys: [experiment]

# One MLflow parent run per multirun; its jobs become child runs.
callbacks:
  mlflow_parent:
    _target_: aldmp_torch.tracking.MlflowMultirunCallback
