# The whole DAG in a few minutes on 2 cores: tiny members, small calibration sets, few trials.
# Same shape as the paper (five members, subsets 1-2 to 1-5) so the tables have the paper's rows.
# Writes under results/smoke, so it never touches a full run's results/.
results: results/smoke
device: cpu
seeds: [1, 2, 3, 4, 5]
train:
  hidden_sizes: [32, 32]
  n_envs: 16
  batch_size: 64
  total_updates: 200
  warmup_steps: 20
  eval_every: 100
  eval_trials: 20
  eval_calibration: 50
  log_every: 50
  probe_states: 50
calibration:
  n_cal: 200
  horizon: 60
alphas: [0.06, 0.2]
evaluation:
  trials: 40
  subsets: ["1-2", "1-3", "1-4", "1-5"]
certify:
  policies: ["ensemble1-5_multiple", "ensemble1-5_multiple_joint", "members"]
  n_cert: [20, 50]
coverage:
  n_fresh: 100
  trials: 40
risk:
  selection_trials: 40
  n_cert: 40
subsets:
  n_joint: 40
