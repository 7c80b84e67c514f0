# Root config of `aldmp-compare`: read runs from the tracking store, write reports/<name>/report.md.
#   aldmp-compare experiments=paper_sim
#   aldmp-compare sweep=<sweep id>              (the aldmp.sweep_id tag of a multirun's jobs)
#   aldmp-compare experiments=paper_real "filter=params.\`dataset.name\` = 'msr_action3d'"
defaults:
  - tracking: sqlite
  - override hydra/job_logging: console
  - override hydra/hydra_logging: none
  - _self_

experiments: null  # MLflow experiment name or list of names (null: every experiment)
sweep: null        # only the jobs of this multirun
filter: null       # extra MLflow search filter string
name: null         # report folder under output_dir (default: experiments / sweep / "all")
output_dir: outputs/reports  # `reports` regenerates the committed reports
metric: accuracy   # accuracy | balanced_accuracy | macro_f1
quiet: false       # true: only warnings and errors on stderr

hydra:
  help:
    app_name: aldmp-compare
    template: |-
      aldmp-compare: tables and figures (Figs. 9 and 10 analogues, warp sweeps, skill learning)
      from finished aldmp-run runs in the MLflow store (configs/compare.yaml).

      Usage: aldmp-compare [KEY=VALUE ...]

      Settings:
        experiments=NAME or '[A,B]'   MLflow experiment(s) to read (default: every experiment)
        sweep=ID                      only the jobs of one sweep (aldmp-run -m prints the id)
        filter="..."                  extra MLflow search filter, e.g.
                                      "params.`dataset.name` = 'msr_action3d'"
        name=NAME                     report folder name (default: the experiments or sweep)
        output_dir=DIR                where report folders go (default outputs/reports, outside
                                      the committed tree); output_dir=reports regenerates the
                                      committed reports
        metric=accuracy               accuracy | balanced_accuracy | macro_f1
        quiet=true                    only warnings and errors on stderr
        tracking.uri=URI              the MLflow store (default $$MLFLOW_TRACKING_URI, else
                                      sqlite:///mlflow.db); tracking=server for a server

      Examples:
        aldmp-compare experiments=paper_sim
        aldmp-compare sweep=<sweep id> name=my_sweep
        aldmp-compare experiments=paper_real output_dir=reports
  output_subdir: null
  run:
    dir: .
  job:
    chdir: false
