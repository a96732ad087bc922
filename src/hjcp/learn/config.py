"""``DDPGConfig``: every hyperparameter of a member's training, in one dataclass."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from hjcp.core.paper import PAPER_ALPHA


# Fields set by the job that runs the training, not by the config's `train:` section.
RUNTIME_FIELDS = ("threads", "device")

# A config's `validation:` section of a recipe (how checkpoints are validated and chosen), key by key, and the
# DDPGConfig field that each key sets. `alphas` applies to the curve rule only; `alpha` and `threshold` (one of
# the two) to the success rule only: `threshold` validates at that fixed q, with no calibration (eval_alpha None).
VALIDATION_FIELDS = {"rule": "select_by", "alphas": "eval_alphas", "alpha": "eval_alpha",
                     "threshold": "eval_threshold", "every": "eval_every", "trials": "eval_trials",
                     "calibration": "eval_calibration", "after": "select_after"}
_RULE_KEYS = {"curve": ("alphas",), "success": ("alpha", "threshold")}


def recipe_fields(recipe: dict, where: str = "train") -> dict:
    """A config recipe (``train:`` or ``recipes.<system>``, with its ``validation:`` section) as DDPGConfig's
    fields, the form a checkpoint stores: each validation key becomes its field (``VALIDATION_FIELDS``), and a
    key the recipe leaves out stays out. A key of the other rule than the recipe's is an error naming it, unless
    it is null (how a config laid over another clears it)."""
    fields = {k: v for k, v in recipe.items() if k != "validation"}
    section = dict(recipe.get("validation") or {})
    unknown = sorted(set(section) - set(VALIDATION_FIELDS))
    if unknown:
        raise ValueError(f"{where}.validation: unknown keys {unknown}; its keys are {sorted(VALIDATION_FIELDS)}")
    rule = section.get("rule", DDPGConfig.__dataclass_fields__["select_by"].default)
    for other, keys in _RULE_KEYS.items():
        for key in keys:
            if other != rule and section.get(key) is not None:
                raise ValueError(f"{where}.validation.{key} applies to the {other} rule only, and the rule here is "
                                 f"{rule!r}: set {key}: null, or rule: {other}")
    if section.get("alpha") is not None and section.get("threshold") is not None:
        raise ValueError(f"{where}.validation: alpha and threshold are both set; the success rule validates at "
                         "q_hat(alpha), or at the fixed q = threshold without calibration: set one of them")
    for key, value in section.items():
        if key == "alphas" and rule != "curve" or value is None and key != "alphas":
            continue  # the other rule's key, or a key cleared by a config laid over another: the default stands
        fields[VALIDATION_FIELDS[key]] = value
    if section.get("threshold") is not None:
        fields["eval_alpha"] = None  # a fixed threshold: the validation filter is not calibrated
    return fields


def recipe_section(fields: dict) -> dict:
    """DDPGConfig's fields as a config recipe, the inverse of ``recipe_fields`` where the fields are a whole
    DDPGConfig's: the validation fields that its rule reads gathered into ``validation``."""
    out = {k: v for k, v in fields.items() if k not in VALIDATION_FIELDS.values()}
    rule = fields["select_by"]
    section = {"rule": rule}
    for key in ("every", "trials", "calibration", "after"):
        section[key] = fields[VALIDATION_FIELDS[key]]
    if rule == "curve":
        section["alphas"] = fields["eval_alphas"]
    elif fields["eval_alpha"] is None:
        section["threshold"] = fields["eval_threshold"]
    else:
        section["alpha"] = fields["eval_alpha"]
    return {**out, "validation": section}


@dataclass
class DDPGConfig:
    """Every hyperparameter of a member's training; field names are the config's ``train:`` keys.

    Each field says what it does beside it; the types and bounds of all but the
    runtime fields are the schema's (``src/hjcp/schemas/config.schema.yaml``).
    """

    hidden_sizes: list[int] = field(default_factory=lambda: [256, 256])  # ReLU layers of actor and critic
    gamma: float = 0.99  # discount of the safety backup; 0.95 is too myopic here (docs/training.md)
    gamma_start: float | None = None  # if set, gamma rises linearly from this to `gamma` ...
    gamma_anneal_fraction: float = 0.5  # ... over this fraction of the updates
    actor_lr: float = 1e-4  # AdamW learning rates at the start of the schedule
    critic_lr: float = 1e-3
    weight_decay: float = 0.0  # AdamW's decoupled weight decay, both networks
    # torch's fused AdamW kernel, one step for all of a network's tensors: the same update up to rounding,
    # about 0.6 ms less per update on one CPU thread (docs/training.md)
    fused_adamw: bool = False
    lr_schedule: str = "cosine"  # "constant" or "cosine" (decays to lr_final_fraction of the start)
    lr_final_fraction: float = 0.1  # cosine schedule's last learning rate, as a share of the first
    tau: float = 0.005  # soft target update: target <- (1 - tau) target + tau online, every update
    batch_size: int = 256  # transitions per gradient update, drawn uniformly from the buffer
    buffer_size: int = 1_000_000  # replay capacity in transitions (a ring: the oldest go first)
    n_envs: int = 64  # environments stepped in one batch by the collector
    switching_fraction: float = 0.5  # share of environments that run the q = 0 switching rule
    switching_threshold_max: float = 3.0  # switching envs draw q ~ U[0, max] per episode (0: the paper's q = 0)
    wide_reset_fraction: float = 0.0  # share of resets drawn from the system's training_reset box, not the trial box
    # Share of resets drawn from the system's hard_reset box (Highway: its hardest encounter, inside the trial
    # box); exclusive with wide_reset_fraction, so that a run draws from one training box.
    hard_reset_fraction: float = 0.0
    updates_per_step: int = 4  # gradient updates per batched environment step
    # The actor (pi_safe) steps on every policy_delay-th update only, as in TD3; the critic and the soft target
    # updates run on every update. 1 is plain DDPG; 2 drops half the actor steps, about 15% of a member's
    # training time on a 2-core EPYC (docs/training.md).
    policy_delay: int = 1
    total_updates: int = 45_000  # gradient updates of the whole run (the budget)
    warmup_steps: int = 250  # batched steps of nominal/random data before the first update
    exploration_noise: float = 0.1  # std of the Gaussian noise on pi_safe in the exploring envs
    random_action_prob: float = 0.1  # chance that an exploring env takes a uniform random action
    grad_clip: float = 10.0  # max gradient norm; 0 disables clipping
    twin_critics: bool = False  # clipped double-Q (as in TD3): the target takes the min of two critics
    # The actor maximises Q + progress_weight * (forward speed after its control): where Q is flat, as
    # far from every hazard, pi_safe drives on instead of idling; 0 is the paper's pure safety maximiser.
    progress_weight: float = 0.0
    # If set, the progress term acts only where Q(x, pi_safe(x)) > progress_above: nearer the failure set,
    # pi_safe is the pure safety maximiser again. None: the term acts everywhere.
    progress_above: float | None = None
    eval_every: int = 2_500  # updates between validations (checkpoint candidates), from select_after on
    eval_trials: int = 500  # held-out trials of each validation
    eval_threshold: float = 0.0  # switching threshold q of the validation filter (when eval_alpha is null)
    eval_alpha: float | None = PAPER_ALPHA  # if set, validate at the calibrated q_hat(eval_alpha) instead
    eval_calibration: int = 1_000  # calibration trajectories behind that q_hat
    select_after: float = 0.3  # fraction of training before a checkpoint can be chosen
    # How a validation ranks checkpoints (hjcp.pipeline.train_member.SELECTORS): "success" of Algorithm 1 at
    # q_hat(eval_alpha), or "curve", the member's quality on its alpha curve (best success among the config's
    # alphas with violation <= quality.max_violation).
    select_by: str = "success"
    # Train to quality: stop once the validation quality (the selector's, e.g. the curve's best success) is at
    # least stop_quality at stop_patience consecutive validations, or once the best quality has not risen at
    # stop_plateau consecutive validations (hjcp.learn.stopping); total_updates stays the cap and the horizon of
    # the schedules. None trains to total_updates.
    stop_quality: float | None = None
    stop_patience: int = 2
    stop_plateau: int | None = None
    # A training that stops at that plateau below stop_quality trains again from fresh streams of its own, at
    # most this many times; the member is the attempt whose chosen checkpoint ranks first (hjcp.learn.ddpg.train).
    stop_restarts: int = 0
    # The alphas of each curve validation (select_by: curve); null is the workflow's alpha grid. A subset is a
    # cheaper validation whose quality can only be lower, on the same trials, than the whole grid's.
    eval_alphas: list[float] | None = None
    log_every: int = 500  # updates between CSV log rows (logging only: hjcp.pipeline.provenance.LOGGING_ONLY)
    probe_states: int = 1_000  # fixed states whose mean V is logged and whose |V| the guard bounds
    threads: int = 1  # torch threads (runtime: set by the job, not the config)
    device: str = "cpu"  # where tensors live (runtime: the config's top-level device)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Types and bounds come from the workflow schema's ``train`` section, the one place that states them."""
        from hjcp.core.schema import check_section

        if not isinstance(self.threads, int) or isinstance(self.threads, bool) or self.threads < 1:
            raise ValueError(f"train.threads must be a positive integer, got {self.threads!r}")
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in RUNTIME_FIELDS}
        # every validation field's bounds, also those of the other rule than this recipe's (which it never reads)
        section = {key: fields.pop(field) for key, field in VALIDATION_FIELDS.items()}
        check_section("train", {**fields, "validation": section})
        if self.wide_reset_fraction and self.hard_reset_fraction:
            raise ValueError("train.wide_reset_fraction and train.hard_reset_fraction are both set; training "
                             "resets draw from one training box, so set one of them to 0")

    @classmethod
    def from_dict(cls, values: dict) -> "DDPGConfig":
        """Build from a config mapping; an unknown key is an error that names it."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown train config keys {unknown}; known keys: {sorted(known)}")
        return cls(**values)
