# The second system, whose answer is known: a double integrator braking before a wall
# (src/hjcp/double_integrator.py). Same workflow, same learner, calibration, filters and certificate:
#   snakemake -c2 all --configfile configs/double_integrator.yaml
# Its known_answer stage writes results/double_integrator/known_answer/summary.{csv,md}: the IoU of
# each member's {V > 0} with the true safe set, coverage against the member's own V* (with Lemma 1's
# exact test) and against the grid value, and the violation rate beside the share no controller can save.
results: results/double_integrator
seeds: [1, 2, 3]
env:
  system: double_integrator
# This system's whole recipe. A run reads the recipe of its env.system only, so the highway's tuning in
# config.yaml (progress_weight, policy_delay, the curve selector, ...) never reaches this one; fields left
# out take the hjcp.DDPGConfig defaults.
recipes:
  double_integrator:
    hidden_sizes: [64, 64]
    gamma: 0.99
    total_updates: 10000          # ten seeds at IoU >= 0.964 (README); 6,000 left seed 2 at IoU 0.904
    n_envs: 64
    updates_per_step: 4
    batch_size: 256
    switching_threshold_max: 0.3  # margins are capped at 1 here (10x the highway's scale for its q)
    wide_reset_fraction: 0.5      # half the resets span both sides of the braking boundary
    select_by: success            # docking needs no failure first, so success ranks safety too
    select_after: 0.3
    eval_every: 1000
    eval_trials: 300
    eval_calibration: 500
calibration:
  n_cal: 2000
alphas: [0.01, 0.02, 0.06, 0.1, 0.2]
evaluation:
  trials: 1000
  subsets: ["1-2", "1-3"]
certify:
  policies: ["ensemble1-3_multiple", "members"]
  n_cert: [100, 500, 1000]
