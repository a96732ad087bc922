# Paper-reproduction defaults for `snakemake -c2 all`: every section the workflow reads, each key at its
# default. Every key is described, typed and bounded in src/hjcp/schemas/config.schema.yaml, whose defaults
# are this file (tests/pipeline/test_config.py holds the two equal; docs/config.md's key table is generated
# from the schema). A key the schema does not know stops the run.
results: results        # every output goes under this folder (tests/smoke.yaml's is results/smoke)
reference: reference/highway  # the reference run that `all` compares this run with (null: none)
device: auto            # auto | cpu | cuda
seeds: [1, 2, 3, 4, 5]  # the paper's members 1-5

env:
  system: highway       # hjcp.systems.SYSTEMS; configs/double_integrator.yaml runs the second system
  # oncoming: front     # the default, which follows the public code; lateral follows the paper's prose

# Each system's training recipe: what differs from hjcp.DDPGConfig's defaults (src/hjcp/learn/config.py), each
# with why; a field left out takes its default (256x256 networks, gamma 0.99, 64 environments, 4 updates per
# step, batches of 256, switching thresholds q ~ U[0, 3]). A run trains with the recipe of its env.system only,
# so that one system's tuning never reaches another (configs/double_integrator.yaml gives that system's).
recipes:
  highway:
    total_updates: 55000          # the cap, and the horizon of the cosine schedule (training stops at quality, below)
    actor_lr: 0.0002              # twice the default, because the actor steps on every second update only
    policy_delay: 2               # TD3's delayed actor; critic and soft targets step on every update
    progress_weight: 0.15         # pi_safe breaks near-ties towards progress (docs/training.md)
    hard_reset_fraction: 0.25     # a quarter of training resets from the hardest encounter (docs/training.md)
    fused_adamw: true             # torch's fused AdamW kernel: faster per update (docs/training.md)
    # How checkpoints are validated and chosen: from 18% of the cap on, every 2,500 updates (the default), on
    # the alpha curve (best success among these alphas with violation <= quality.max_violation, on 1,000
    # held-out trials behind 1,000 calibration trajectories; about 5 s each).
    validation:
      rule: curve
      alphas: [0.005, 0.02, 0.06, 0.1, 0.2]
      trials: 1000
      after: 0.18
    # Train to quality (hjcp.learn.stopping): stop once the validated quality is >= 0.97 at two validations in
    # a row (stop_patience's default), or once a positive quality has not risen for four; the checkpoint is the
    # validated one of best quality. Up to its stop a member's weights are those of 55,000 updates to a fixed
    # count (docs/training.md).
    stop_quality: 0.97
    stop_plateau: 4
    # A member that stops at that plateau below 0.97 trains again from fresh streams of its own, at most twice;
    # the member is the attempt of best validated quality. Only a member short of its target restarts, so the
    # others' weights are those of a recipe without this key (docs/training.md).
    stop_restarts: 2

# Overrides of the running system's recipe, key by key (tests/smoke.yaml shrinks the members this way).
train: {}

calibration:
  n_cal: 10000          # |D_cal| of the paper
  horizon: null         # H of every V* rollout; null is the system's trial length (200 steps here)

# Down to 0.001, which n_cal = 10,000 still supports (the conformal rank stays <= n_cal); up to 0.4, so that the
# risk-controlled alpha (results/tables/risk.md) is limited by epsilon rather than by the top of the grid.
alphas: [0.001, 0.002, 0.005, 0.01, 0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.3, 0.4]

quality:
  max_violation: 0.05   # a member's quality: its best success among alphas with violation <= this

evaluation:
  trials: 1000          # per cell; the paper's protocol is trials: 50
  seed: 0
  subsets: ["1-2", "1-3", "1-4", "1-5"]
  strategies: [single, multiple]
  # hjcp.safety.modes.MODES; per_member is the paper's. closed_loop_tested, the one with a guarantee at deployment,
  # calibrates every member and the full ensemble by rollouts of the deployed filter (the deployment section's
  # settings): in `all` at tables.alpha and certify.alpha, and at every alpha in `snakemake -c2 deployment`.
  modes: [per_member, bonferroni, joint, closed_loop_tested]
  # true: `all` runs closed_loop_tested at every alpha too. Its calibration is rollouts of the deployed filter and
  # of pi_safe from each release state, arithmetic-bound (docs/workflow.md), so the whole grid costs `all` several
  # times the two alphas' time.
  rollout_every_alpha: false

tables:
  alpha: 0.06

# Phase 2 (Theorem 1) at certify.alpha for these policies ("members": each member under Algorithm 1).
certify:
  alpha: 0.06
  policies: ["ensemble1-5_multiple", "ensemble1-5_multiple_bonferroni", "ensemble1-5_multiple_joint",
             "ensemble1-5_multiple_closed_loop_tested", "members"]
  n_cert: [50, 100, 500, 1000, 5000]
  delta: 0.05
  seed: 0

# The coverage audit's fresh calibration-like states (a); its deployed states (b) are the evaluation trials'.
coverage:
  n_fresh: 2000

# Risk-controlled alpha (Learn then Test on the evaluation cells), certified on n_cert fresh trials.
risk:
  epsilon: 0.05         # the target trial violation rate
  delta: 0.05           # the guarantee fails with probability at most delta
  n_cert: 1000

# Every ensemble of two or more members at tables.alpha, in every mode and strategy, against its best member.
subsets:
  all: true             # false leaves the stage out of `all`
  n_joint: 2000         # states of each subset's own joint calibration
  margins: {violation: 0.005, success: 0.01}   # an ensemble's non-inferiority to its best member (paired tests)

# The primary comparison (hjcp.evaluate.primary), fixed here before any data: the full ensemble in each
# configuration (null: every strategy in every mode of evaluation, at most 8) at tables.alpha against its best
# member, on a fresh paired stream of its own. Its size: the fewest trials (a multiple of `step`, at most
# `max_trials`) at which each contrast has power >= `power` when the ensemble is as good as its best member, at
# the discordances measured on the evaluation trials, under Holm over the family at family-wise `level`.
primary:
  configurations: null
  margins: {violation: 0.005, success: 0.01}
  level: 0.05
  power: 0.8
  step: 1000
  max_trials: 40000
  seed: 0

# Calibration on the states where the deployed filter releases pi_nom (hjcp.safety.closed_loop), for every member
# and the full ensemble. closed_loop_tested (in evaluation.modes, so in `all` at the alphas it names): the
# open-loop quantiles at alpha/8 ... 3 alpha, largest first, each kept while an exact test on `trials` fresh
# release states shows coverage >= 1 - alpha at level `delta`. `snakemake -c2 deployment` (not part of `all`)
# runs the modes here at every alpha: closed_loop_tested at the alphas that `all` leaves out, and closed_loop,
# a heuristic at deployment (q_0 is the open-loop quantile; each iteration
# deploys at q_k on `trials` fresh trials and raises q to the quantile of one release state per trial, until it
# rises by at most `tolerance`; q_hat comes from `final_trials` more).
deployment:
  modes: [closed_loop, closed_loop_tested]
  trials: 1000
  max_iterations: 4
  tolerance: 0.02
  final_trials: 2000
  delta: 0.05

# `snakemake -c2 adaptive` (not part of `all`): the adaptive mode (hjcp.safety.adaptive), whose threshold starts
# at the open-loop quantile and moves after each batch of trials by the bound's errors observed at release states,
# beside the fixed modes on the same trials at tables.alpha, at the training distribution and under each shift.
adaptive:
  step: 0.1             # per release state, in units of the scores' scale: q += step * scale * (errors - alpha * states)
  batch: 50             # trials per batch; a batch's errors move the next batch's threshold
  trials: 5000          # per sequence, a multiple of batch
  seed: 0
  shifts:                 # per system, as recipes: a system without an entry runs the training distribution only
    highway:
      hard_start: {initial: hard_reset}      # trials start in the system's hardest encounter
      lateral: {env: {oncoming: lateral}}    # the paper's prose: the lateral vehicle is the oncoming one

# `snakemake -c2 draws` (not part of `all`): 30 random five-member ensembles from a pool of ten members, each
# in every mode and strategy against its own best member (hjcp.evaluate.draws).
draws:
  pool: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
  size: 5
  count: 30
  seed: 0               # the draws and their bootstrap
  per_job: 5
  modes: [per_member, bonferroni, joint, closed_loop_tested]

figures:
  env_seed: 0           # the initial state drawn for Fig. 4
