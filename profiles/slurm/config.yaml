# SLURM execution: pip install snakemake-executor-plugin-slurm, then
#   snakemake --profile profiles/slurm all
# Runtimes are minutes, memory MB; adjust slurm_partition/slurm_account to your cluster.
executor: slurm
jobs: 50
# Each cluster job (a group of cells included) takes one core: a group runs its jobs in series, with their
# runtimes summed, rather than asking for a core per job (more than a small node has).
cores: 1
latency-wait: 60
rerun-incomplete: true
show-failed-logs: true
default-resources:
  slurm_partition: "standard"
  runtime: 10
  mem_mb: 2000
  cpus_per_task: 1
# Single evaluation cells take seconds each: bundle them, 20 to one cluster job (an evaluate job runs one
# controller at every alpha, about half a minute, and goes alone).
groups:
  evaluate_selection: cells
  evaluate_nominal: cells
group-components:
  cells: 20
set-threads:
  train: 1
  calibrate: 1
  evaluate: 1
  evaluate_rollout: 1
  evaluate_nominal: 1
  evaluate_selection: 1
  certify: 1
  adaptive_run: 1
set-resources:
  train:
    runtime: 30
    mem_mb: 2000
  calibrate:
    runtime: 15
    mem_mb: 3000
  evaluate:
    runtime: 20
    mem_mb: 2000
  evaluate_rollout:
    runtime: 20
    mem_mb: 2000
  closed_loop_quantiles:
    runtime: 20
    mem_mb: 2000
  closed_loop_quantiles_grid:
    runtime: 30
    mem_mb: 2000
  evaluate_rollout_grid:
    runtime: 20
    mem_mb: 2000
  evaluate_selection:
    runtime: 10
    mem_mb: 2000
  certify:
    runtime: 20
    mem_mb: 2000
  fig4_env:
    runtime: 5
    mem_mb: 2000
  value_slice:
    runtime: 5
    mem_mb: 2000
  joint_residuals:
    runtime: 20
    mem_mb: 4000
  coverage_audit:
    runtime: 20
    mem_mb: 3000
  subset_cells:
    runtime: 60
    mem_mb: 3000
  risk:
    runtime: 30
    mem_mb: 2000
  known_answer:
    runtime: 10
    mem_mb: 2000
  # The adaptive target: one job per distribution, about 2.5 minutes each at 5,000 trials on a 2-core EPYC
  adaptive_run:
    runtime: 30
    mem_mb: 3000
