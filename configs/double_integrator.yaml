# The second system, whose answer is known: a double integrator braking before a wall
# (src/hjcp/systems/double_integrator.py). Same workflow, same learner, calibration, filters and certificate:
#   snakemake -c2 all --configfile configs/double_integrator.yaml
# Its known_answer stage writes results/double_integrator/known_answer/summary.{csv,md}: the IoU of
# each member's {V > 0} with the true safe set, coverage against the member's own V* (with Lemma 1's
# exact test) and against the grid value, and the violation rate beside the share no controller can save.
results: results/double_integrator
reference: null  # the reference run is of the highway
seeds: [1, 2, 3]
env:
  system: double_integrator
# This system's recipe: what differs from the hjcp.DDPGConfig defaults, each with why (gamma 0.99, 64
# environments, 4 updates per step, batches of 256 and checkpoints from 30% of training on are the defaults).
# A run reads the recipe of its env.system only, so the highway's tuning in config.yaml (progress_weight,
# policy_delay, the curve selector, ...) never reaches this one.
recipes:
  double_integrator:
    hidden_sizes: [64, 64]        # a 2-D state: small networks learn its value in 10,000 updates
    total_updates: 10000          # ten seeds at IoU >= 0.964 (docs/known_answer.md); 6,000 left seed 2 at IoU 0.904
    switching_threshold_max: 0.3  # margins are capped at 1 here (10x the highway's scale for its q)
    wide_reset_fraction: 0.5      # half the resets span both sides of the braking boundary
    validation:                   # ten validations over the short run, cheap beside it
      every: 1000
      trials: 300
      calibration: 500
calibration:
  n_cal: 2000
alphas: [0.01, 0.02, 0.06, 0.1, 0.2]
evaluation:
  trials: 1000
  subsets: ["1-2", "1-3"]
certify:
  policies: ["ensemble1-3_multiple", "members"]
  n_cert: [100, 500, 1000]
