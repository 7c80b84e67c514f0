# Root config of `aldmp-compare`: read runs from the tracking store, write reports/<name>/report.md.
#   aldmp-compare experiments=paper_sim
#   aldmp-compare sweep=<sweep id>              (the aldmp.sweep_id tag of a multirun's jobs)
#   aldmp-compare experiments=paper_real "filter=params.\`dataset.name\` = 'msr_action3d'"
defaults:
  - tracking: sqlite
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

experiments: null  # MLflow experiment name or list of names (null: every experiment)
sweep: null        # only the jobs of this multirun
filter: null       # extra MLflow search filter string
name: null         # report folder under output_dir (default: experiments / sweep / "all")
output_dir: reports
metric: accuracy   # accuracy | balanced_accuracy | macro_f1

hydra:
  output_subdir: null
  run:
    dir: .
  job:
    chdir: false
