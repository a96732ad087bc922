# The second system, whose answer is known: a double integrator braking before a wall
# (src/hjcp/double_integrator.py). Same workflow, same learner, calibration, filters and certificate:
#   snakemake -c2 all --configfile configs/double_integrator.yaml
# Its known_answer stage writes results/double_integrator/known_answer/summary.{csv,md}: the IoU of
# each member's {V > 0} with the true safe set, coverage against the grid value, and the violation rate.
results: results/double_integrator
seeds: [1, 2, 3]
env:
  system: double_integrator
train:
  hidden_sizes: [64, 64]
  total_updates: 15000          # 6,000 left seed 2 with a pi_safe that drives into the wall (README)
  eval_every: 1000
  eval_trials: 300
  eval_calibration: 500
  switching_threshold_max: 0.3  # margins are capped at 1 here (10x the highway's scale for its q)
  wide_reset_fraction: 0.5      # half the resets span both sides of the braking boundary
  hard_reset_fraction: 0        # the highway's hard box is the highway's; this system resets from its wide box
calibration:
  n_cal: 2000
alphas: [0.01, 0.02, 0.06, 0.1, 0.2]
evaluation:
  trials: 1000
  subsets: ["1-2", "1-3"]
certify:
  policies: ["ensemble1-3_multiple", "members"]
  n_cert: [100, 500, 1000]
