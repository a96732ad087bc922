commit: c6699f5ce6521ec12fe95117e0e0d382c8bcd384
command: make run
machine:
  cpu: AMD EPYC
  cores: 2
  python: 3.11.7
  torch: 2.13.0+cpu
  hjcp: 0.2.0
  system: Linux 6.18.44-fc-v5725
  bench_train: 226.9 updates/s
config:
  results: results
  reference: reference/highway
  device: auto
  seeds:
  - 1
  - 2
  - 3
  - 4
  - 5
  env:
    system: highway
  recipes:
    highway:
      total_updates: 55000
      actor_lr: 0.0002
      policy_delay: 2
      progress_weight: 0.15
      hard_reset_fraction: 0.25
      fused_adamw: true
      validation:
        rule: curve
        alphas:
        - 0.005
        - 0.02
        - 0.06
        - 0.1
        - 0.2
        trials: 1000
        after: 0.18
      stop_quality: 0.97
      stop_plateau: 4
      stop_restarts: 2
  train: {}
  calibration:
    n_cal: 10000
    horizon: null
  alphas:
  - 0.001
  - 0.002
  - 0.005
  - 0.01
  - 0.02
  - 0.04
  - 0.06
  - 0.08
  - 0.1
  - 0.15
  - 0.2
  - 0.3
  - 0.4
  quality:
    max_violation: 0.05
  evaluation:
    trials: 1000
    seed: 0
    subsets:
    - 1-2
    - 1-3
    - 1-4
    - 1-5
    strategies:
    - single
    - multiple
    modes:
    - per_member
    - bonferroni
    - joint
    - closed_loop_tested
    rollout_every_alpha: false
  tables:
    alpha: 0.06
  certify:
    alpha: 0.06
    policies:
    - ensemble1-5_multiple
    - ensemble1-5_multiple_bonferroni
    - ensemble1-5_multiple_joint
    - ensemble1-5_multiple_closed_loop_tested
    - members
    n_cert:
    - 50
    - 100
    - 500
    - 1000
    - 5000
    delta: 0.05
    seed: 0
  coverage:
    n_fresh: 2000
  risk:
    epsilon: 0.05
    delta: 0.05
    n_cert: 1000
  subsets:
    all: true
    n_joint: 2000
    margins:
      violation: 0.005
      success: 0.01
  primary:
    configurations: null
    margins:
      violation: 0.005
      success: 0.01
    level: 0.05
    power: 0.8
    step: 1000
    max_trials: 40000
    seed: 0
  deployment:
    modes:
    - closed_loop
    - closed_loop_tested
    trials: 1000
    max_iterations: 4
    tolerance: 0.02
    final_trials: 2000
    delta: 0.05
  adaptive:
    step: 0.1
    batch: 50
    trials: 5000
    seed: 0
    shifts:
      highway:
        hard_start:
          initial: hard_reset
        lateral:
          env:
            oncoming: lateral
  draws:
    pool:
    - 1
    - 2
    - 3
    - 4
    - 5
    - 6
    - 7
    - 8
    - 9
    - 10
    size: 5
    count: 30
    seed: 0
    per_job: 5
    modes:
    - per_member
    - bonferroni
    - joint
    - closed_loop_tested
  figures:
    env_seed: 0
wall: 12.4 min of Snakemake for `all` (202 jobs) and 0.7 min for the known answer, 824 s in all on a fresh
  clone with the creation of .venv, nothing else running
job_seconds:
  train: 493.1
  primary: 280.7
  eval: 194.5
  subsets: 156.6
  quantiles: 65.3
  coverage: 58.7
  certify: 58.0
  figures: 54.1
  calibrate: 41.0
  calibration: 24.3
  tables: 18.8
  risk: 17.8
  compare_reference: 3.8
  results_page: 2.0
  findings: 0.4
