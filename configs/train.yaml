# Root config of `aldmp-run`. Pick one option per group; `features`, `classifier` and `peers`
# take a list of options compared in one run, e.g.
#   aldmp-run features=[aldmp,dmp] classifier=[linear_svm,rbf_svm] split.ratios=[0.1,0.3]
#   aldmp-run experiment=paper_sim            (configs/experiment/*.yaml reproduce the paper)
#   aldmp-run -m split.seeds=[0],[1],[2]      (a sweep: one MLflow parent run, one child a job)
defaults:
  - dataset: sim_recognition
  - features: [aldmp, dmp, bspline]
  - classifier: [linear_svm]
  - peers: []
  - split: ratio
  - warp: paper
  - tracking: sqlite
  - hydra: default
  - _self_
  - experiment: null

task: recognition   # recognition | skills
name: default       # MLflow experiment name (experiment files set their own)
seed: 0             # global seed (splits use split.seeds)
progress: true      # tqdm progress bars (on stderr)
quiet: false        # true: no progress bars or INFO messages, only warnings, errors and the results
print_table: true   # print the result table at the end
model_logging: true # log each trained feature x classifier model and each peer recognizer to MLflow (aldmp-predict; aldmp-export for feature models)
objective: null     # final metric returned to Hydra sweepers, e.g. accuracy/aldmp/linear_svm/r0.2/mean
