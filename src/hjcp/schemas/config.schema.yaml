$schema: "https://json-schema.org/draft/2020-12/schema"
title: hjcp workflow config
description: >
  Paper-reproduction settings for the hjcp Snakemake workflow. Every section is
  closed (additionalProperties: false), so a misspelt key stops the run before any job.
type: object
additionalProperties: false
properties:
  results:
    description: >
      folder that every output goes under; a run with another folder (the smoke config's
      results/smoke) can never overwrite this one
    type: string
    pattern: "^[^{}*?]+$"
    minLength: 1
    default: results
  reference:
    description: >
      a reference run's tables, in a folder laid out as results/ is (reference/highway: the run
      that the README quotes); `all` tests each headline rate of this run against it
      (results/comparison.md, hjcp.report.compare) and the results page shows the verdicts.
      null: no comparison
    type: ["null", string]
    minLength: 1
    default: reference/highway
  device:
    description: where tensors live; auto picks CUDA when torch sees a GPU
    type: string
    enum: [auto, cpu, cuda]
    default: auto
  seeds:
    description: member seeds; the paper's members 1 to 5
    type: array
    items: {type: integer, minimum: 0}
    minItems: 1
    uniqueItems: true
    default: [1, 2, 3, 4, 5]
  env:
    description: >
      the system (hjcp.systems.SYSTEMS) and its options; the other keys go to its constructor. The registry
      checks the system's name and each option's type and bounds (hjcp.systems.SYSTEM_OPTIONS), so a new
      system needs no entry here
    type: object
    default: {}
    properties:
      system:
        description: which hjcp.systems entry to run
        type: string
        default: highway
  recipes:
    description: >
      each system's training recipe (hjcp.DDPGConfig fields, validation as one section) by system name; a run
      takes its env.system's only, so one system's tuning never reaches another. A name that is no system is an
      error. The default is the highway's recipe, config.yaml's
    type: object
    default:
      highway: {total_updates: 55000, actor_lr: 0.0002, policy_delay: 2, progress_weight: 0.15,
                hard_reset_fraction: 0.25, fused_adamw: true,
                validation: {rule: curve, alphas: [0.005, 0.02, 0.06, 0.1, 0.2], trials: 1000, after: 0.18},
                stop_quality: 0.97, stop_plateau: 4, stop_restarts: 2}
    additionalProperties: {$ref: "#/properties/train"}
  train:
    description: >
      overrides of the running system's recipe (recipes.<system>), key by key; fields set in neither take
      the hjcp.DDPGConfig defaults
    type: object
    additionalProperties: false
    # keys that were once train: keys of their own, and where they live now
    x-moved: {select_by: validation.rule, eval_alphas: validation.alphas,
              eval_alpha: "validation.alpha (eval_alpha: null, a fixed q without calibration, is validation.threshold)",
              eval_threshold: validation.threshold, eval_every: validation.every, eval_trials: validation.trials,
              eval_calibration: validation.calibration, select_after: validation.after}
    default: {}
    properties:
      hidden_sizes: {description: "ReLU layers of actor and critic", type: array, items: {type: integer, minimum: 1}, minItems: 1}
      gamma: {description: "discount of the safety backup", type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      gamma_start: {description: "if set, gamma rises linearly from this to gamma over gamma_anneal_fraction of training", type: [number, "null"], exclusiveMinimum: 0, exclusiveMaximum: 1}
      gamma_anneal_fraction: {description: "the share of training over which gamma rises from gamma_start", type: number, minimum: 0, maximum: 1}
      actor_lr: {description: "AdamW learning rate of the actor at the start of the schedule", type: number, exclusiveMinimum: 0}
      critic_lr: {description: "AdamW learning rate of the critic at the start of the schedule", type: number, exclusiveMinimum: 0}
      weight_decay: {description: "AdamW's decoupled weight decay, both networks", type: number, minimum: 0}
      fused_adamw: {description: "torch's fused AdamW kernel (the same update up to rounding, faster)", type: boolean}
      lr_schedule: {description: "constant, or cosine decay to lr_final_fraction of the first rate", type: string, enum: [constant, cosine]}
      lr_final_fraction: {description: "the cosine schedule's last learning rate, as a share of the first", type: number, minimum: 0, maximum: 1}
      tau: {description: "soft target update per update", type: number, minimum: 0, maximum: 1}
      batch_size: {description: "transitions per gradient update", type: integer, minimum: 1}
      buffer_size: {description: "replay capacity in transitions", type: integer, minimum: 1}
      n_envs: {description: "environments stepped in one batch by the collector", type: integer, minimum: 1}
      switching_fraction: {description: "share of environments that run the switching rule, with q ~ U[0, switching_threshold_max] per episode", type: number, minimum: 0, maximum: 1}
      switching_threshold_max: {description: "the switching environments' largest threshold q (0: the paper's q = 0)", type: number, minimum: 0}
      wide_reset_fraction: {description: "share of resets from the system's wide training box (exclusive with hard_reset_fraction)", type: number, minimum: 0, maximum: 1}
      hard_reset_fraction: {description: "share of training resets from the system's hard_reset box (exclusive with wide_reset_fraction)", type: number, minimum: 0, maximum: 1}
      updates_per_step: {description: "gradient updates per batched environment step", type: integer, minimum: 1}
      policy_delay: {description: "the actor steps on every policy_delay-th update (TD3); 1 is plain DDPG", type: integer, minimum: 1}
      total_updates: {description: "the budget: the cap of training, and the horizon of the schedules", type: integer, minimum: 1}
      warmup_steps: {description: "batched steps of nominal and random data before the first update", type: integer, minimum: 0}
      exploration_noise: {description: "std of the Gaussian noise on pi_safe in the exploring environments", type: number, minimum: 0}
      random_action_prob: {description: "chance that an exploring environment takes a uniform random action", type: number, minimum: 0, maximum: 1}
      grad_clip: {description: "largest gradient norm (0: none)", type: number, minimum: 0}
      twin_critics: {description: "clipped double-Q as in TD3", type: boolean}
      progress_weight: {description: "weight of forward speed in pi_safe's objective (0: pure safety)", type: number, minimum: 0}
      progress_above: {description: "the progress term acts only where Q(x, pi_safe(x)) exceeds this (null: everywhere)", type: ["number", "null"]}
      validation:
        description: >-
          how training validates and chooses a member's checkpoint: every `every` updates from the share `after` of
          training on, on `trials` held-out trials behind `calibration` calibration trajectories, ranked by `rule`
          (hjcp.pipeline.train_member.SELECTORS). `curve`: the member's quality on its alpha curve over `alphas`
          (null: the workflow's alphas), its best success among them with violation at most quality.max_violation.
          `success`: Algorithm 1's success at q_hat(`alpha`), or at the fixed q = `threshold` without calibration
          when `threshold` is set instead
        type: object
        additionalProperties: false
        properties:
          rule: {description: "curve or success (hjcp.pipeline.train_member.SELECTORS)", enum: [success, curve]}
          alphas: {description: "curve: the alphas of each validation's curve (null: the workflow's alphas)", type: [array, "null"], minItems: 1, items: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}}
          alpha: {description: "success: validate at q_hat(alpha)", type: [number, "null"], exclusiveMinimum: 0, exclusiveMaximum: 1}
          threshold: {description: "success: validate at this fixed q instead, without calibration", type: [number, "null"]}
          every: {description: updates between validations, type: integer, minimum: 1}
          trials: {description: held-out trials of each validation, type: integer, minimum: 1}
          calibration: {description: calibration trajectories behind each validation's q_hat, type: integer, minimum: 1}
          after: {description: share of training before a checkpoint can be chosen, type: number, minimum: 0, maximum: 1}
      stop_quality: {description: "train to quality (hjcp.learn.stopping): stop once the validated quality is at least this at stop_patience validations in a row; null trains to total_updates", type: [number, "null"], minimum: 0, maximum: 1}
      stop_patience: {description: "validations in a row at stop_quality before training stops", type: integer, minimum: 1}
      stop_plateau: {description: "stop once a positive best quality has not risen for this many validations (null: never)", type: [integer, "null"], minimum: 1}
      stop_restarts: {description: "a training that stops at that plateau below stop_quality trains again from fresh streams of its own (train-restart, init-restart), at most this many times; the member is the attempt whose chosen checkpoint ranks first", type: integer, minimum: 0}
      log_every: {description: "updates between training-log rows (logging only, not a parameter: changing it reruns nothing)", type: integer, minimum: 1}
      probe_states: {description: "fixed states whose mean V is logged and whose |V| the divergence guard bounds", type: integer, minimum: 1}
  calibration:
    description: "Phase 1's calibration set of each member (Section 4.1.1)"
    type: object
    additionalProperties: false
    default: {}
    properties:
      n_cal: {description: calibration trajectories per member, type: integer, minimum: 1, default: 10000}
      horizon: {description: "H of every V* rollout of the run (calibration, coverage, joint and closed-loop calibration); null: the system's trial length", type: [integer, "null"], minimum: 1, default: null}
  primary:
    description: "the primary comparison (hjcp.evaluate.primary): the full ensemble in each configuration against its best member, on a fresh paired stream sized by a power calculation; fixed before any data"
    type: object
    additionalProperties: false
    default: {}
    properties:
      configurations:
        description: "configuration keys of the full ensemble (a strategy, then a mode's suffix: multiple, single_joint), each in evaluation's strategies and modes, at most 8; null: every one"
        type: ["null", array]
        items: {type: string}
        minItems: 1
        maxItems: 8
        uniqueItems: true
        default: null
      margins:
        description: "non-inferiority margins: the ensemble's violation at most its best member's plus violation, its success at least the member's less success"
        type: object
        additionalProperties: false
        default: {violation: 0.005, success: 0.01}
        properties:
          violation: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.005}
          success: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.01}
      level: {description: "the family-wise level of Holm's adjustment over the contrasts", type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.05}
      power: {description: "each contrast's power, when the ensemble is as good as its best member, that sets the stream's size", type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.8}
      step: {description: the stream's size is a multiple of this, type: integer, minimum: 1, default: 1000}
      max_trials: {description: "the stream's size at most (the power reached there is reported when it falls short)", type: integer, minimum: 1, default: 40000}
      seed: {description: seed of the primary stream of initial states, type: integer, minimum: 0, default: 0}
  deployment:
    description: "calibration by rollouts of the deployed filter (hjcp.safety.closed_loop): the settings of every such mode, and the deployment target (snakemake deployment), which runs every member and the full ensemble at every alpha in its modes that evaluation.modes lacks and in the rollout modes of evaluation.modes that all runs at fewer alphas (evaluation.rollout_every_alpha), with their coverage audit and the deployment table"
    type: object
    additionalProperties: false
    default: {}
    properties:
      modes:
        description: "modes calibrated by rollouts (hjcp.safety.modes.MODES entries with closed_loop) that the deployment target runs at every alpha; a rollout mode of evaluation.modes runs in all (at the alphas that evaluation.rollout_every_alpha gives) and, where all leaves alphas out, here at every alpha whether listed or not"
        type: array
        items: {type: string}
        uniqueItems: true
        default: [closed_loop, closed_loop_tested]
      trials: {description: "trials per stream (one release state each): per iteration, per tested threshold; more where alpha needs them", type: integer, minimum: 1, default: 1000}
      max_iterations: {description: closed_loop's iterations at most before the final stream, type: integer, minimum: 1, default: 4}
      tolerance: {description: "closed_loop's fixed point: the quantile rose by at most this share of itself", type: number, minimum: 0, exclusiveMaximum: 1, default: 0.02}
      final_trials: {description: "closed_loop's final stream at the converged threshold, whose release states give q_hat", type: integer, minimum: 1, default: 2000}
      delta: {description: "closed_loop_tested's level: its threshold fails to cover at 1 - alpha with probability at most delta", type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.05}
  adaptive:
    description: "the adaptive target (snakemake adaptive; not in all): the adaptive mode (hjcp.safety.adaptive), whose threshold moves between batches of trials by the bound's observed errors, beside the paper's mode, the joint mode and closed_loop_tested on the same trials at tables.alpha, for every member and the full ensemble, at the training distribution and under each shift"
    type: object
    additionalProperties: false
    default: {}
    properties:
      step: {description: "the update per release state in units of the scores' scale (a member's: its calibration residuals' standard deviation; the ensemble's multiplier is in units of the joint scales): q += step * scale * (errors - alpha * states) after each batch", type: number, minimum: 0, default: 0.1}
      batch: {description: "trials per batch: the threshold is fixed within one, and a batch's errors move the next one's", type: integer, minimum: 1, default: 50}
      trials: {description: "trials of each sequence, a multiple of batch", type: integer, minimum: 1, default: 5000}
      seed: {description: seed of the sequences' initial states, type: integer, minimum: 0, default: 0}
      shifts:
        description: "system -> name -> a distribution that no mode was calibrated for, for that system's runs: env, options of the system that replace env's; initial, where trials start (paper: the system's initial law; hard_reset: its hardest encounter). The training distribution (none) always runs"
        type: object
        additionalProperties:
          type: object
          additionalProperties:
            type: object
            additionalProperties: false
            properties:
              env: {type: object}
              initial: {type: string, enum: [paper, hard_reset]}
        default:
          highway:
            hard_start: {initial: hard_reset}
            lateral: {env: {oncoming: lateral}}
  alphas:
    description: miscoverage levels evaluated; must include tables.alpha and certify.alpha
    type: array
    items: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
    minItems: 1
    uniqueItems: true
    default: [0.001, 0.002, 0.005, 0.01, 0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.3, 0.4]
  evaluation:
    description: "the evaluation cells: every controller at every alpha on the same trials"
    type: object
    additionalProperties: false
    default: {}
    properties:
      trials: {description: trials per cell (the paper used 50), type: integer, minimum: 1, default: 1000}
      seed: {description: seed of the evaluation stream of initial states, type: integer, minimum: 0, default: 0}
      subsets:
        description: ensemble subsets by member seed, as ranges "1-3" or lists "1+3+5"
        type: array
        items: {type: string, pattern: "^[0-9]+(-[0-9]+|(\\+[0-9]+)*)$"}
        uniqueItems: true
        default: ["1-2", "1-3", "1-4", "1-5"]
      strategies:
        description: names in hjcp.safety.strategies.STRATEGIES, which checks them (so a new strategy is one entry there)
        type: array
        items: {type: string}
        minItems: 1
        uniqueItems: true
        default: [single, multiple]
      modes:
        description: >-
          calibration modes in hjcp.safety.modes.MODES, which checks them (a new mode is one entry there).
          per_member (the paper's) is evaluated for every subset at every alpha; each other mode for the full
          ensemble and, if it is computed from scores alone, for every subset at tables.alpha; a mode that also
          calibrates one member (closed_loop_tested, calibrated by rollouts of the deployed filter with the
          deployment section's settings) for every member too. A mode computed from scores runs at every alpha,
          one calibrated by rollouts at the alphas of evaluation.rollout_every_alpha
        type: array
        items: {type: string}
        minItems: 1
        uniqueItems: true
        default: [per_member, bonferroni, joint, closed_loop_tested]
      rollout_every_alpha:
        description: >-
          whether all runs the modes of evaluation.modes that calibrate by rollouts (closed_loop_tested) at every
          alpha; false (their cost: a calibration by rollouts per alpha) runs them at tables.alpha and
          certify.alpha only, and the deployment target (snakemake deployment) at the rest of the grid
        type: boolean
        default: false
  coverage:
    description: the coverage audit (hjcp.evaluate.coverage); its (b) states come from the evaluation trials (evaluation.trials)
    type: object
    additionalProperties: false
    default: {}
    properties:
      n_fresh: {description: fresh calibration-like states per member and for the ensemble, type: integer, minimum: 1, default: 2000}
  risk:
    description: risk-controlled alpha (hjcp.evaluate.risk) for a trial-level violation target, selected on the evaluation cells
    type: object
    additionalProperties: false
    default: {}
    properties:
      epsilon: {description: target trial violation rate, type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.05}
      delta: {description: the guarantee fails with probability at most delta, type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.05}
      n_cert: {description: fresh trials of the certificate at the chosen alpha, type: integer, minimum: 1, default: 1000}
  subsets:
    description: every ensemble of two or more members at tables.alpha, in every mode and strategy (hjcp.evaluate.subsets)
    type: object
    additionalProperties: false
    default: {}
    properties:
      all: {description: build the stage (26 subsets for five seeds), type: boolean, default: true}
      n_joint: {description: "states of each subset's own joint calibration (the full ensemble's is the coverage stage's, of calibration.n_cal states)", type: integer, minimum: 2, default: 2000}
      margins:
        description: non-inferiority margins of an ensemble against its best member, paired on the same trials (hjcp.evaluate.subsets)
        type: object
        additionalProperties: false
        default: {}
        properties:
          violation: {description: how much higher its violation rate may be, type: number, minimum: 0, exclusiveMaximum: 1, default: 0.005}
          success: {description: how much lower its success rate may be, type: number, minimum: 0, exclusiveMaximum: 1, default: 0.01}
  draws:
    description: "the draws target (snakemake draws), random ensembles from a pool of members, each against its best member (hjcp.evaluate.draws)"
    type: object
    additionalProperties: false
    default: {}
    properties:
      pool: {description: seeds of the pool (members train as in seeds), type: array, items: {type: integer, minimum: 0}, minItems: 2, uniqueItems: true, default: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}
      size: {description: members per draw, type: integer, minimum: 2, default: 5}
      count: {description: "draws (every one of C(pool, size) if it is at least that)", type: integer, minimum: 1, default: 30}
      seed: {description: seed of the draws and of their bootstrap, type: integer, minimum: 0, default: 0}
      per_job: {description: draws per job, type: integer, minimum: 1, default: 5}
      modes:
        description: calibration modes of each draw (hjcp.safety.modes.MODES); one calibrated by rollouts costs a calibration per draw, with the deployment section's settings
        type: array
        items: {type: string}
        minItems: 1
        uniqueItems: true
        default: [per_member, bonferroni, joint, closed_loop_tested]
  tables:
    description: "the paper's Tables 1 and 2"
    type: object
    additionalProperties: false
    default: {}
    properties:
      alpha: {description: the alpha of Tables 1 and 2, type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.06}
  certify:
    description: "Phase 2 (Theorem 1): certificates of the switched policies on fresh trials"
    type: object
    additionalProperties: false
    default: {}
    properties:
      alpha: {description: the alpha of the certified filters, type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.06}
      policies:
        description: controller names; "members" expands to every member under Algorithm 1
        type: array
        items: {type: string, pattern: "^(members|nominal|member[0-9]+|ensemble[0-9]+((-|\\+)[0-9]+)*_[a-z_]+)$"}
        minItems: 1
        default: ["ensemble1-5_multiple", "ensemble1-5_multiple_bonferroni", "ensemble1-5_multiple_joint",
                  "ensemble1-5_multiple_closed_loop_tested", "members"]
      n_cert:
        description: "N_cert: fresh trials of each certificate, one certificate for each"
        type: array
        items: {type: integer, minimum: 1}
        minItems: 1
        uniqueItems: true
        default: [50, 100, 500, 1000, 5000]
      delta: {description: "the certificate's lower bound is at confidence 1 - delta", type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.05}
      seed: {description: seed of the certificates' trials, type: integer, minimum: 0, default: 0}
  quality:
    description: "a member's quality on its alpha curve (training's curve rule, Table 2's best member)"
    type: object
    additionalProperties: false
    default: {}
    properties:
      max_violation:
        description: a member's quality is its best success among the alphas whose violation is at most this
        type: number
        minimum: 0
        maximum: 1
        default: 0.05
  figures:
    description: "the figures' own draws"
    type: object
    additionalProperties: false
    default: {}
    properties:
      env_seed: {description: seed of the initial state drawn for fig4_env, type: integer, minimum: 0, default: 0}
