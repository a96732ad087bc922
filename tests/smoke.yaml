# The whole DAG in a few minutes on 2 cores: tiny members, small calibration sets, few trials.
# Three members, not the paper's five: each job costs about 4 s, most of it importing torch, so the
# member count sets the DAG's time (74 jobs against 107 with five). Every stage and rule still runs,
# subsets of every size included; tests/report/test_tables.py checks the five-member tables' paper columns.
# Writes under results/smoke, so it never touches a full run's results/.
results: results/smoke
reference: null  # the reference run is of config.yaml
device: cpu
seeds: [1, 2, 3]
train:
  hidden_sizes: [32, 32]
  n_envs: 16
  batch_size: 64
  total_updates: 200
  warmup_steps: 20
  validation: {every: 100, trials: 20, calibration: 50}
  log_every: 50
  probe_states: 50
calibration:
  n_cal: 200
  horizon: 60
alphas: [0.06, 0.2]
evaluation:
  trials: 40
  subsets: ["1-2", "1-3"]
certify:
  policies: ["ensemble1-3_multiple", "ensemble1-3_multiple_joint", "members"]
  n_cert: [20, 50]
coverage:
  n_fresh: 100
risk:
  n_cert: 40
subsets:
  n_joint: 40
deployment:
  trials: 40
  max_iterations: 2
  final_trials: 60
draws:
  pool: [1, 2, 3]
  size: 2
  count: 2
  per_job: 1
adaptive:
  trials: 40
  batch: 10
primary:
  step: 50
  max_trials: 200
