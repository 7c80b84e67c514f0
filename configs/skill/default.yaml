# Options of the skill-learning experiment (Sec. 5), read by aldmp_torch.skills.experiment.run.
# Same values as aldmp_torch.skills.experiment.DEFAULTS.
# steps / max_speed: the reproductions are compared along arc length, so only the Euler error of
# the path matters. With the speed clip, 1000 steps are converged on every set here (KUKA
# cube-pick, whose fitted speed profiles spike across pauses: median leave-one-out MSE of AL-DMP
# 8.16e-4 at 1000 steps, 8.14e-4 at 16000; without the clip 3.5e-3 at 1000 steps).
n_basis: 20            # N, basis functions of the forcing term (AL-DMP and DMP)
n_speed_basis: 20      # M, basis functions of the AL-DMP speed profile (eq. 27)
aldmp: {}              # further ALDMPConfig options (alpha_z, alpha_x, scaling, method, ...)
dmp: {}                # further DMPConfig options
bandwidth: auto        # tricube bandwidth h (eq. 43): "auto" or a number in query units
bandwidth_k: null      # auto: h = factor x distance to the k-th nearest example; null: k = 2 (m + 1)
bandwidth_factor: 1.5  # auto: the factor (> 1, so that the k-th neighbour keeps weight ~0.35)
method: constant       # constant: the paper's weighted average (eqs. 42, 45); linear: local-linear
on_empty: raise        # fixed h and a query outside every kernel: raise | widen (use the auto h)
rank_tol: 0.1          # query directions spreading less than this x the largest are ignored
steps: 1000            # Euler steps per reproduced movement (dt = duration / steps)
min_speed: 0.05        # speed clip of Algorithm 1, as fractions of the mean speed L / T: it changes
max_speed: 10.0        #   the timing only, never the path (eqs. 37-39), and keeps Euler steps short
n_eval: 200            # samples along arc length for the MSE of eq. 46
chunk_size: 256        # held-out queries generalized and integrated together (results do not depend on it)
subsets: pooled        # pooled | groups (one subset per group, e.g. participant) | groups_and_pooled
datasets: null         # name -> data set config (with optional `subsets`); null: the `dataset` group
on_error: skip         # demonstrations that cannot be fitted: skip (reported) | raise
figures: true          # Figs. 3, 4/7 and 6 analogues
n_examples: 2          # examples in Figs. 3 and 6 (median and 90th percentile of the DMP error)
dtype: float64         # float32 | float64
