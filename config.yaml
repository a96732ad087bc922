# Paper-reproduction defaults for `snakemake -c2 all`. Every key is described, typed and
# bounded in src/hjcp/schemas/config.schema.yaml; a key the schema does not know stops the run.
device: auto            # auto | cpu | cuda
seeds: [1, 2, 3, 4, 5]  # the paper's members 1-5

env:
  system: highway       # hjcp.systems.SYSTEMS; configs/double_integrator.yaml runs the second system
  # oncoming: front     # the default, which follows the public code; lateral follows the paper's prose

# Each system's training recipe: what differs from hjcp.DDPGConfig's defaults (src/hjcp/learn/config.py), each
# with why; a field left out takes its default (256x256 networks, gamma 0.99, 64 environments, 4 updates per
# step, batches of 256, switching thresholds q ~ U[0, 3], checkpoints from 30% of training on, 1,000
# calibration trajectories behind each validation). A run trains with the recipe of its env.system only, so that
# one system's tuning never reaches another (configs/double_integrator.yaml gives that system's).
recipes:
  highway:
    total_updates: 55000          # the cap, and the horizon of the cosine schedule (training stops at quality, below)
    actor_lr: 0.0002              # twice the default, because the actor steps on every second update only
    policy_delay: 2               # TD3's delayed actor; critic and soft targets step on every update
    progress_weight: 0.15         # pi_safe breaks near-ties towards progress (docs/training.md)
    hard_reset_fraction: 0.25     # a quarter of training resets from the hardest encounter (docs/training.md)
    fused_adamw: true             # torch's fused AdamW kernel: faster per update (docs/training.md)
    # Train to quality (hjcp.learn.stopping): from 10,000 updates on, every 2,500 (eval_every's default), validate
    # on the alpha curve (best success among eval_alphas with violation <= quality.max_violation, on 1,000
    # held-out trials; about 5 s each) and stop once the quality is >= 0.97 at two validations in a row
    # (stop_patience's default), or once a positive quality has not risen for four; the checkpoint is the
    # validated one of best quality. Up to its stop a member's weights are those of 55,000 updates to a fixed
    # count (docs/training.md).
    select_by: curve
    eval_trials: 1000
    select_after: 0.18
    eval_alphas: [0.005, 0.02, 0.06, 0.1, 0.2]
    stop_quality: 0.97
    stop_plateau: 4

# Overrides of the running system's recipe, key by key (tests/smoke.yaml shrinks the members this way).
train: {}

calibration:
  n_cal: 10000          # |D_cal| of the paper
  horizon: null         # H of the V* rollout; null is the system's trial length (200 steps here)

# `snakemake -c2 deployment` (not part of `all`: about 12 minutes on two cores): every member and the full
# ensemble calibrated on the states where the deployed filter releases pi_nom (hjcp.safety.closed_loop).
# closed_loop: q_0 is the open-loop quantile; each iteration deploys at q_k on `trials` fresh trials and raises q
# to the quantile of one release state per trial, until it rises by at most `tolerance`; q_hat comes from
# `final_trials` more. closed_loop_tested: the open-loop quantiles at alpha/8 ... 3 alpha, largest first, each
# kept while an exact test on `trials` fresh release states shows coverage >= 1 - alpha at level `delta`.
deployment:
  modes: [closed_loop, closed_loop_tested]
  trials: 1000
  max_iterations: 4
  tolerance: 0.02
  final_trials: 2000
  delta: 0.05

# Down to 0.001, which n_cal = 10,000 still supports (the conformal rank stays <= n_cal); up to 0.4, so that the
# risk-controlled alpha (results/tables/risk.md) is limited by epsilon rather than by the top of the grid.
alphas: [0.001, 0.002, 0.005, 0.01, 0.02, 0.04, 0.06, 0.08, 0.10, 0.15, 0.20, 0.30, 0.40]

quality:
  max_violation: 0.05   # a member's quality: its best success among alphas with violation <= this

evaluation:
  trials: 1000          # per cell; the paper's protocol is trials: 50
  seed: 0
  subsets: ["1-2", "1-3", "1-4", "1-5"]
  strategies: [single, multiple]
  modes: [per_member, bonferroni, joint]   # hjcp.safety.modes.MODES; per_member is the paper's

subsets:
  margins: {violation: 0.005, success: 0.01}   # an ensemble's non-inferiority to its best member (paired tests)

tables:
  alpha: 0.06

certify:
  alpha: 0.06
  policies: ["ensemble1-5_multiple", "ensemble1-5_multiple_bonferroni", "ensemble1-5_multiple_joint", "members"]
  n_cert: [50, 100, 500, 1000, 5000]
  delta: 0.05
  seed: 0

figures:
  env_seed: 0
