# Hydra's own settings for `aldmp-run` (package `hydra`).
defaults:
  - override job_logging: aldmp

run:
  dir: outputs/${name}/${now:%Y-%m-%d_%H-%M-%S}_${aldmp.unique:}  # unique per process
sweep:
  dir: outputs/multirun/${name}/${now:%Y-%m-%d_%H-%M-%S}_${aldmp.unique:}
  subdir: ${hydra.job.num}
job:
  chdir: false  # relative paths (data, sqlite:///mlflow.db) stay relative to where you run
  config:
    override_dirname:
      kv_sep: "="
      item_sep: ","
      # the parent run, sweep id and store reach each job as overrides (tracking.py): not in names
      exclude_keys: [experiment, tracking.parent_run_id, tracking.sweep_id, tracking.sweep_uri]

# One MLflow parent run per multirun; its jobs become child runs.
callbacks:
  mlflow_parent:
    _target_: aldmp_torch.tracking.MlflowMultirunCallback

# `aldmp-run --help` ($APP_CONFIG_GROUPS: the option files of each group; `--hydra-help`: Hydra's
# own flags).
help:
  app_name: aldmp-run
  template: |-
    aldmp-run: train and evaluate trajectory features (AL-DMP, DMP, B-spline) and classifiers,
    or learn skills, with every result recorded in one MLflow run (configs/train.yaml).

    Usage:
      aldmp-run [KEY=VALUE ...]          one run
      aldmp-run -m KEY=A,B ...           a sweep: one job per value, one MLflow parent run

    Examples (quote values with [ ] or , so that zsh and bash pass them through):
      aldmp-run                                    simulated reaches, 3 feature types, linear SVM
      aldmp-run experiment=paper_sim               Sec. 6.1 / Fig. 9
      aldmp-run experiment=paper_real              Sec. 6.2 / Fig. 10 on MSR Action3D
      aldmp-run experiment=skill_sim               Sec. 5.1: generalization of via-point reaches
      aldmp-run 'features=[aldmp,dmp]' 'split.ratios=[0.1,0.3]' features.aldmp.n_basis=30
      aldmp-run -m 'split.seeds=[0],[1],[2]'       a sweep over seeds
      aldmp-run dataset=csv dataset.loader.path=my.csv    your own data (long format)
      aldmp-run quiet=true                         only warnings, errors and the results
      aldmp-run hydra.verbose=aldmp_torch          the project's debug messages too

    At the end a run prints its MLflow run id, experiment, tracking URI and the names of the
    models it logged (for aldmp-predict, aldmp-register, aldmp-export); a sweep prints its sweep
    id and parent run. Messages go to stderr and to outputs/<name>/<time>/cli.log. A key that no
    config defines is refused (with or without +), naming the close match; bad values end with
    one "error: ..." line and exit status 2.

    Settings: task (recognition | skills), name (MLflow experiment), seed, progress, quiet,
    print_table, model_logging, objective; the groups' keys, e.g. split.ratios, split.seeds,
    features.aldmp.n_basis, dataset.loader.path, tracking.uri.
    Show the composed config: aldmp-run --cfg job [KEY=VALUE ...]

    Config groups (GROUP=OPTION; features, classifier and peers take lists, e.g. 'peers=[dtw_1nn]'):
    $APP_CONFIG_GROUPS
    Hydra's own options: aldmp-run --hydra-help
