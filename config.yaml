# Paper-reproduction defaults for `snakemake -c2 all`. Every key is described, typed and
# bounded in src/hjcp/schemas/config.schema.yaml; a key the schema does not know stops the run.
device: auto            # auto | cpu | cuda
seeds: [1, 2, 3, 4, 5]  # the paper's members 1-5

env:
  system: highway       # hjcp.systems.SYSTEMS; configs/double_integrator.yaml runs the second system
  # oncoming: front     # the default, which follows the public code; lateral follows the paper's prose

# Each system's training recipe: fields of hjcp.DDPGConfig (src/hjcp/ddpg.py); fields left out take its
# defaults. A run trains with the recipe of its env.system only, so that one system's tuning never reaches
# another (configs/double_integrator.yaml gives that system's).
recipes:
  highway:
    hidden_sizes: [256, 256]
    gamma: 0.99                   # 0.95 is too myopic here: see README, "Training the members"
    total_updates: 55000          # about 7 min per member on a 2-core EPYC with two members training at once
    n_envs: 64
    updates_per_step: 4
    batch_size: 256
    actor_lr: 0.0002              # twice DDPGConfig's, because the actor steps on every second update only
    policy_delay: 2               # TD3's delayed actor; critic and soft targets step on every update
    switching_threshold_max: 3.0  # switching envs draw q ~ U[0, 3] per episode (0 = the paper's rule)
    progress_weight: 0.15         # pi_safe breaks near-ties towards progress (README, "Training the members")
    hard_reset_fraction: 0.25     # a quarter of training resets from the hardest encounter (README, "Training the members")
    fused_adamw: true             # torch's fused AdamW kernel: faster per update (README, "Training the members")
    # The delayed actor at twice the rate, progress 0.15 and 55,000 updates: the recipe that held on ten EPYC seeds
    # (README, "Training the members").
    # The checkpoint: of those every 5,000 updates from 30% of training on, the one of best quality on its alpha
    # curve (best success among alphas with violation <= 0.05), on 1,000 held-out validation trials at q_hat
    # from 1,000 held-out calibration trajectories; the eight validations cost about 90 s a member on the EPYC.
    select_by: curve
    select_after: 0.3
    eval_every: 5000
    eval_trials: 1000
    eval_calibration: 1000

# Overrides of the running system's recipe, key by key (tests/smoke.yaml shrinks the members this way).
train: {}

calibration:
  n_cal: 10000          # |D_cal| of the paper
  horizon: null         # H of the V* rollout; null is the system's trial length (200 steps here)

# Down to 0.001, which n_cal = 10,000 still supports (the conformal rank stays <= n_cal).
alphas: [0.001, 0.002, 0.005, 0.01, 0.02, 0.04, 0.06, 0.08, 0.10, 0.15, 0.20]

quality:
  max_violation: 0.05   # a member's quality: its best success among alphas with violation <= this

evaluation:
  trials: 1000          # per cell; the paper's protocol is trials: 50
  seed: 0
  subsets: ["1-2", "1-3", "1-4", "1-5"]
  strategies: [single, multiple]
  modes: [per_member, bonferroni, joint]   # hjcp.ensemble_calibration.MODES; per_member is the paper's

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
