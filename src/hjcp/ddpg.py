"""DDPG for the discounted HJ safety Q-function (the paper's eq. 1), batched over environments.

Read top to bottom: the hyperparameters (``DDPGConfig``), the backup target,
the data collection, and the training loop with validation-based checkpoint
choice.

The critic regresses onto

    y = (1 - gamma) h(x) + gamma * min(h(x), V'(x')),

where ``V'(x') = Q_target(x', pi_target(x'))``, except when ``x'`` is a
failure state: the trial stops there, so ``V'(x') = h(x')``, as in the
paper's V* recursion. Without that terminal rule the critic is never told
what failure is worth.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import pandas as pd
import torch
from torch import nn

from hjcp.env import Highway
from hjcp.member import DDPGMember, build_networks
from hjcp.networks import Critic
from hjcp.paper_values import PAPER_ALPHA
from hjcp.seeding import stream
from hjcp.sampling import mixed_starts
from hjcp.systems import Env, check_env_hooks


# Fields set by the job that runs the training, not by the config's `train:` section.
RUNTIME_FIELDS = ("threads", "device")


@dataclass
class DDPGConfig:
    """Every hyperparameter of a member's training; field names are the config's ``train:`` keys.

    Each field says what it does beside it; the types and bounds of all but the
    runtime fields are the schema's (``src/hjcp/schemas/config.schema.yaml``).
    """

    hidden_sizes: list[int] = field(default_factory=lambda: [256, 256])  # ReLU layers of actor and critic
    gamma: float = 0.99  # discount of the safety backup; 0.95 is too myopic here (README)
    gamma_start: float | None = None  # if set, gamma rises linearly from this to `gamma` ...
    gamma_anneal_fraction: float = 0.5  # ... over this fraction of the updates
    actor_lr: float = 1e-4  # AdamW learning rates at the start of the schedule
    critic_lr: float = 1e-3
    weight_decay: float = 0.0  # AdamW's decoupled weight decay, both networks
    # torch's fused AdamW kernel, one step for all of a network's tensors: the same update up to rounding,
    # about 0.6 ms less per update on one CPU thread (README, "Training the members")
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
    # training time on a 2-core EPYC (README, "Training the members").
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
    # How a validation ranks checkpoints (hjcp.training.SELECTORS): "success" of Algorithm 1 at q_hat(eval_alpha),
    # or "curve", the member's quality on its alpha curve (best success among alphas with violation <= 0.05).
    select_by: str = "success"
    log_every: int = 500  # updates between CSV log rows (logging only: hjcp.provenance.LOGGING_ONLY)
    probe_states: int = 1_000  # fixed states whose mean V is logged and whose |V| the guard bounds
    threads: int = 1  # torch threads (runtime: set by the job, not the config)
    device: str = "cpu"  # where tensors live (runtime: the config's top-level device)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Types and bounds come from the workflow schema's ``train`` section, the one place that states them."""
        from hjcp.config import check_section

        if not isinstance(self.threads, int) or isinstance(self.threads, bool) or self.threads < 1:
            raise ValueError(f"train.threads must be a positive integer, got {self.threads!r}")
        check_section("train", {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                                if f.name not in RUNTIME_FIELDS})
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


class TrainingDivergedError(RuntimeError):
    """Training stopped because a loss, a weight or V left its finite, margin-derived range."""


# A correct V is a discounted minimum of margins, so it lies within the range of h; the guard
# allows this many times the largest |h| seen in the warm-up data before it calls training diverged.
DIVERGENCE_FACTOR = 10.0


class DivergenceGuard:
    """Stops training as soon as a loss, a weight or V on the probe states is non-finite or out of bounds.

    With ``B = DIVERGENCE_FACTOR * max |h|`` over the warm-up transitions:
    ``|V| <= B``, ``|actor loss| <= B`` (it is ``-mean Q``) and the critic loss
    ``<= critics * (2B)^2`` (a squared error between two values within ``B``).
    """

    def __init__(self, seed: int, margins: torch.Tensor, critics: int = 1):
        self.seed = int(seed)
        self.value_bound = DIVERGENCE_FACTOR * max(float(margins.abs().max()), 1.0)
        self.loss_bounds = {"critic loss": critics * (2 * self.value_bound) ** 2, "actor loss": self.value_bound}

    def _fail(self, update: int, quantity: str, value: float, bound: float) -> None:
        raise TrainingDivergedError(
            f"member {self.seed}: training diverged at update {update}: {quantity} = {value:.4g} "
            f"(finite and within {bound:.4g} expected); no checkpoint was written. "
            "Lower train.critic_lr or train.actor_lr, or raise train.grad_clip")

    def losses(self, update: int, critic_loss: torch.Tensor, actor_loss: torch.Tensor) -> None:
        for (name, bound), loss in zip(self.loss_bounds.items(), (critic_loss, actor_loss)):
            value = float(loss.detach())
            if not abs(value) <= bound:  # NaN fails too
                self._fail(update, name, value, bound)

    def weights(self, update: int, networks: dict[str, nn.Module]) -> None:
        for label, net in networks.items():
            for name, param in net.named_parameters():
                bad = int((~torch.isfinite(param)).sum())
                if bad:
                    self._fail(update, f"{label} weight {name} ({bad} non-finite entries)", float("nan"), math.inf)

    def values(self, update: int, v: torch.Tensor) -> None:
        worst = float(v.abs().max()) if v.numel() else 0.0
        if not worst <= self.value_bound:
            self._fail(update, "max |V| on the probe states", worst, self.value_bound)


def backup_target(h_x: torch.Tensor, h_next: torch.Tensor, v_next: torch.Tensor, gamma: float) -> torch.Tensor:
    """The discounted safety backup, with failure next states valued at ``h(x')``."""
    v_next = torch.where(h_next <= 0, h_next, v_next)
    return (1 - gamma) * h_x + gamma * torch.minimum(h_x, v_next)


class Batch(NamedTuple):
    """Transitions as an update reads them: ``(x, u, x')``, and what the update needs of both states, their
    margins ``h`` and their network features (the shared normalizer's map)."""

    x: torch.Tensor
    u: torch.Tensor
    x_next: torch.Tensor
    h: torch.Tensor
    h_next: torch.Tensor
    f: torch.Tensor
    f_next: torch.Tensor


def transitions(env: Env, normalizer: nn.Module, x: torch.Tensor, u: torch.Tensor, x_next: torch.Tensor) -> Batch:
    """``(x, u, x')`` with the margins and features of both states."""
    with torch.no_grad():
        return Batch(x, u, x_next, env.margin(x), env.margin(x_next), normalizer(x), normalizer(x_next))


class ReplayBuffer:
    """A ring buffer of ``Batch`` rows in preallocated tensors.

    The margins and features of a state are computed once, when it is stored, not at each of the
    ``updates_per_step * batch_size / n_envs`` (16 by default) draws of it: every quantity is row by row, so
    they are the same numbers, and an update takes about 3% less time. The features need the fitted normalizer,
    so ``add`` stores none before ``set_normalizer``, which then maps the rows already stored.
    """

    def __init__(self, capacity: int, env: Env, device: torch.device):
        def column(*shape):
            return torch.empty((capacity, *shape), device=device)

        self.env = env
        self.x, self.u, self.x_next = column(env.state_dim), column(env.action_dim), column(env.state_dim)
        self.h, self.h_next = column(), column()
        self.f, self.f_next = column(env.feature_dim), column(env.feature_dim)
        self.normalizer: nn.Module | None = None
        self.capacity, self.size, self.cursor = capacity, 0, 0

    def set_normalizer(self, normalizer: nn.Module) -> None:
        self.normalizer = normalizer
        with torch.no_grad():
            for states, features in ((self.x, self.f), (self.x_next, self.f_next)):
                features[: self.size] = normalizer(states[: self.size])

    def add(self, x: torch.Tensor, u: torch.Tensor, x_next: torch.Tensor) -> None:
        idx = (torch.arange(x.shape[0], device=x.device) + self.cursor) % self.capacity
        self.x[idx], self.u[idx], self.x_next[idx] = x, u, x_next
        with torch.no_grad():
            self.h[idx], self.h_next[idx] = self.env.margin(x), self.env.margin(x_next)
            if self.normalizer is not None:
                self.f[idx], self.f_next[idx] = self.normalizer(x), self.normalizer(x_next)
        self.cursor = (self.cursor + x.shape[0]) % self.capacity
        self.size = min(self.size + x.shape[0], self.capacity)

    def sample(self, batch: int, generator: torch.Generator) -> Batch:
        if self.normalizer is None:
            raise RuntimeError("set_normalizer before the first sample: the stored features are not mapped yet")
        idx = torch.randint(self.size, (batch,), generator=generator, device=generator.device)
        return Batch(*(column.index_select(0, idx) for column in
                       (self.x, self.u, self.x_next, self.h, self.h_next, self.f, self.f_next)))


@dataclass
class TrainResult:
    member: DDPGMember  # the chosen checkpoint
    history: pd.DataFrame  # the CSV training log
    selected_update: int
    wall_s: float
    updates_per_s: float


class _Collector:
    """The parallel training environments.

    A ``switching_fraction`` share runs the switching rule (pi_nom unless
    ``V(f(x, pi_nom(x))) - q <= 0``) with ``q`` drawn from ``U[0, switching_threshold_max]``
    at every episode start (``q = 0`` throughout is the paper's rule); the rest run
    pi_safe with Gaussian noise and, with probability ``random_action_prob``, a uniform
    random action. Episodes restart on failure, success or the horizon.
    """

    def __init__(self, env: Env, cfg: DDPGConfig, generator: torch.Generator):
        self.env, self.cfg, self.g = env, cfg, generator
        check_env_hooks(env, {"hard_reset_fraction": cfg.hard_reset_fraction})
        n = cfg.n_envs
        self.x = self._fresh(n)
        self.t = torch.zeros(n, dtype=torch.long, device=self.x.device)
        self.switching = torch.arange(n, device=self.x.device) < round(cfg.switching_fraction * n)
        self.threshold = self._thresholds(n)

    def _thresholds(self, n: int) -> torch.Tensor:
        return self.cfg.switching_threshold_max * torch.rand(n, generator=self.g, device=self.g.device)

    def _fresh(self, n: int) -> torch.Tensor:
        paper = self.env.sample_initial(n, generator=self.g)
        if self.cfg.hard_reset_fraction:
            other, share = self.env.hard_reset(n, generator=self.g), self.cfg.hard_reset_fraction
        else:
            other, share = self.env.training_reset(n, generator=self.g), self.cfg.wide_reset_fraction
        return mixed_starts(paper, other, share, self.g)

    def step(self, actor: nn.Module | None, critic: nn.Module | None) -> tuple[torch.Tensor, ...]:
        x, cfg, g = self.x, self.cfg, self.g
        u_nom = self.env.nominal_action(x)
        random_u = torch.rand(x.shape[0], self.env.action_dim, generator=g, device=x.device) * 2 - 1
        if actor is None:  # warm-up: the switching share drives nominally, the rest at random
            u = torch.where(self.switching[:, None], u_nom, random_u)
        else:
            with torch.no_grad():
                u_safe = actor(x)
                x_pred = self.env.step(x, u_nom)
                f_pred = critic.normalizer(x_pred)
                nominal_ok = critic.from_features(f_pred, actor.from_features(f_pred)) - self.threshold > 0
                noise = cfg.exploration_noise * torch.randn(x.shape[0], self.env.action_dim, generator=g, device=x.device)
                explore = (u_safe + noise).clamp(-1, 1)
                pick_random = torch.rand(x.shape[0], generator=g, device=x.device) < cfg.random_action_prob
                explore = torch.where(pick_random[:, None], random_u, explore)
                u_switch = torch.where(nominal_ok[:, None], u_nom, u_safe)
                u = torch.where(self.switching[:, None], u_switch, explore)
        x_next = self.env.step(x, u)
        self.t += 1
        ended = self.env.is_failure(x_next) | self.env.reached_goal(x_next) | (self.t >= self.env.horizon)
        fresh = self._fresh(x.shape[0])
        self.x = torch.where(ended[:, None], fresh, x_next)
        self.t = torch.where(ended, torch.zeros_like(self.t), self.t)
        self.threshold = torch.where(ended, self._thresholds(x.shape[0]), self.threshold)
        return x, u, x_next


def actor_objective(env: Env, cfg: DDPGConfig, x: torch.Tensor, u_safe: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """The actor's loss: ``-mean Q(x, pi_safe(x))``, less ``progress_weight`` times the mean forward speed after
    pi_safe's control, counted only where ``Q > progress_above`` when that is set."""
    loss = -q.mean()
    if cfg.progress_weight:
        progress = env.progress(x, u_safe)
        if cfg.progress_above is not None:
            progress = torch.where(q.detach() > cfg.progress_above, progress, torch.zeros_like(progress))
        loss = loss - cfg.progress_weight * progress.mean()
    return loss


def set_learning_rates(cfg: DDPGConfig, update: int, actor_opt: torch.optim.Optimizer,
                       critic_opt: torch.optim.Optimizer) -> None:
    """The schedule's learning rates for the ``update``-th update (counted from 0)."""
    factor = _lr_factor(cfg, update)
    for opt, lr in ((actor_opt, cfg.actor_lr), (critic_opt, cfg.critic_lr)):
        for group in opt.param_groups:
            group["lr"] = lr * factor


def _clip_grad_norm_(grads: list[torch.Tensor], max_norm: float) -> None:
    """``nn.utils.clip_grad_norm_(..., max_norm)`` on one network's gradients, which share a device and a dtype:
    the operations of its foreach path, in its order, without its per-call grouping and wrappers (about 80 us of
    its 150 us here, on every update)."""
    total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
    torch._foreach_mul_(grads, torch.clamp(max_norm / (total + 1e-6), max=1.0))


def _descend(opt: torch.optim.Optimizer, params: list, loss: torch.Tensor, clip: float) -> None:
    grads = list(torch.autograd.grad(loss, params))
    if clip > 0:
        with torch.no_grad():
            _clip_grad_norm_(grads, float(clip))
    for p, gr in zip(params, grads):
        p.grad = gr
    opt.step()


def actor_steps(cfg: DDPGConfig, update: int) -> bool:
    """Whether the actor (and its objective) steps at the ``update``-th update: every ``policy_delay``-th."""
    return update % cfg.policy_delay == 0


def adamw_fused(cfg: DDPGConfig) -> bool | None:
    """AdamW's ``fused`` argument: None, not False, leaves torch its own choice of kernel, as before the option."""
    return cfg.fused_adamw or None


def _gamma(cfg: DDPGConfig, update: int) -> float:
    if cfg.gamma_start is None:
        return cfg.gamma
    progress = min(update / max(cfg.gamma_anneal_fraction * cfg.total_updates, 1), 1.0)
    return cfg.gamma_start + (cfg.gamma - cfg.gamma_start) * progress


def _lr_factor(cfg: DDPGConfig, update: int) -> float:
    if cfg.lr_schedule == "constant":
        return 1.0
    progress = min(update / cfg.total_updates, 1.0)
    return cfg.lr_final_fraction + (1 - cfg.lr_final_fraction) * 0.5 * (1 + math.cos(math.pi * progress))


class _Learner:
    """The actor, the critic(s), their targets and optimisers, and one gradient update of each."""

    def __init__(self, cfg: DDPGConfig, env: Env, generator: torch.Generator, device: torch.device):
        self.cfg, self.env = cfg, env
        check_env_hooks(env, {"progress_weight": cfg.progress_weight})
        self.actor, critic = build_networks(cfg.hidden_sizes, env, generator)
        self.critics = [critic]
        if cfg.twin_critics:
            self.critics.append(Critic(self.actor.normalizer, cfg.hidden_sizes, env.action_dim, generator))
        self.actor.to(device), [c.to(device) for c in self.critics]
        self.actor_target, self.critic_targets = copy.deepcopy((self.actor, self.critics))
        self.actor_params = list(self.actor.net.parameters())
        self.critic_params = [p for c in self.critics for p in c.net.parameters()]
        fused = adamw_fused(cfg)
        self.actor_opt = torch.optim.AdamW(self.actor_params, lr=cfg.actor_lr, weight_decay=cfg.weight_decay,
                                           fused=fused)
        self.critic_opt = torch.optim.AdamW(self.critic_params, lr=cfg.critic_lr, weight_decay=cfg.weight_decay,
                                            fused=fused)
        self.online = self.actor_params + self.critic_params
        self.target = list(self.actor_target.net.parameters()) + [
            p for c in self.critic_targets for p in c.net.parameters()]

    @property
    def critic(self) -> Critic:
        return self.critics[0]

    def networks(self) -> dict[str, nn.Module]:
        return {"actor": self.actor.net, **{f"critic {i + 1}": c.net for i, c in enumerate(self.critics)}}

    def fit_normalizer(self, states: torch.Tensor) -> None:
        """Fix the input map on warm-up states, for the online networks and their targets alike."""
        self.actor.normalizer.fit(states)
        for module in [self.actor_target, *self.critic_targets]:
            module.normalizer.load_state_dict(self.actor.normalizer.state_dict())

    def step(self, batch: Batch, update: int) -> tuple[torch.Tensor, torch.Tensor]:
        """One critic update on ``batch`` and, every ``policy_delay`` updates, one actor update; returns the
        critic's loss and the actor's latest. Every network shares one fixed input map (``fit_normalizer``), so
        ``batch`` carries the features once, not once per network call (``transitions``)."""
        cfg = self.cfg
        set_learning_rates(cfg, update, self.actor_opt, self.critic_opt)
        x, u, f_x = batch.x, batch.u, batch.f
        with torch.no_grad():
            u_next = self.actor_target.from_features(batch.f_next)
            v_next = torch.stack([c.from_features(batch.f_next, u_next) for c in self.critic_targets]).min(0).values
            y = backup_target(batch.h, batch.h_next, v_next, _gamma(cfg, update))
        critic_loss = sum(nn.functional.mse_loss(c.from_features(f_x, u), y) for c in self.critics)
        _descend(self.critic_opt, self.critic_params, critic_loss, cfg.grad_clip)
        if actor_steps(cfg, update):
            # Gradients for the actor only: the critic's weight gradients would be thrown away.
            u_safe = self.actor.from_features(f_x)
            self.actor_loss = actor_objective(self.env, cfg, x, u_safe, self.critic.from_features(f_x, u_safe))
            _descend(self.actor_opt, self.actor_params, self.actor_loss, cfg.grad_clip)
        with torch.no_grad():
            torch._foreach_lerp_(self.target, self.online, cfg.tau)
        # On an update without an actor step, the actor's last loss is reported (and guarded) again.
        return critic_loss, self.actor_loss

    def snapshot(self):
        return copy.deepcopy((self.actor.net.state_dict(), self.critic.net.state_dict()))

    def restore(self, snapshot) -> None:
        self.actor.net.load_state_dict(snapshot[0])
        self.critic.net.load_state_dict(snapshot[1])


class Validator(Protocol):
    """The injected validate step: metrics of the current networks, logged in ``columns`` of the training log."""

    columns: tuple[str, ...]

    def __call__(self, member: DDPGMember) -> dict[str, float]: ...


def best_success(metrics: dict[str, float], update: int) -> tuple:
    """The default checkpoint ranking: highest validation success, then lower violation, then later."""
    return (metrics["val_success"], -metrics["val_violation"], update)


def train(
    cfg: DDPGConfig,
    seed: int,
    env: Env | None = None,
    log: Callable[[str], None] = print,
    validate: Validator | None = None,
    rank: Callable[[dict[str, float], int], tuple] = best_success,
) -> TrainResult:
    """Train one member with seed ``seed``; return the checkpoint that ``rank`` puts first.

    Every ``eval_every`` updates past ``select_after`` of the budget (and at the
    last one) ``validate`` scores the current networks, and the checkpoint that
    ``rank(metrics, update)`` orders highest becomes the member. Without a
    validator the last checkpoint is kept. ``hjcp.training.fit`` injects the
    workflow's validator and ranking, ``hjcp.training.SELECTORS[cfg.select_by]``.
    """
    env = env or Highway()
    device = torch.device(cfg.device)
    torch.set_num_threads(cfg.threads)
    # Weights that decay towards zero turn into denormals, which slow CPU float math several-fold.
    torch.set_flush_denormal(True)
    g_data = stream("train", seed, device=device)
    learner = _Learner(cfg, env, stream("init", seed, device=device), device)
    probe_x = env.sample_initial(cfg.probe_states, generator=stream("probe", seed, device=device))

    buffer = ReplayBuffer(cfg.buffer_size, env, device)
    collector = _Collector(env, cfg, g_data)
    for _ in range(cfg.warmup_steps):
        buffer.add(*collector.step(None, None))
    if buffer.size == 0:
        buffer.add(*collector.step(None, None))
    learner.fit_normalizer(buffer.x[: buffer.size])
    buffer.set_normalizer(learner.actor.normalizer)
    guard = DivergenceGuard(seed, torch.cat((buffer.h[: buffer.size], buffer.h_next[: buffer.size])),
                            len(learner.critics))

    member = DDPGMember(learner.actor, learner.critic, env, cfg.gamma)
    columns = validate.columns if validate is not None else ()
    rows: list[dict] = []
    best: tuple | None = None
    best_state = None
    loss_sums = torch.zeros(2, device=device)
    loss_count = 0
    start = time.perf_counter()
    last_log_time, last_log_update = start, 0
    update = 0
    while update < cfg.total_updates:
        buffer.add(*collector.step(learner.actor, learner.critic))
        for _ in range(cfg.updates_per_step):
            critic_loss, actor_loss = learner.step(buffer.sample(cfg.batch_size, g_data), update)
            guard.losses(update + 1, critic_loss, actor_loss)
            with torch.no_grad():
                loss_sums += torch.stack((critic_loss, actor_loss))
            loss_count += 1
            update += 1

            # A validation before select_after could choose nothing, so none is run there.
            validating = (update % cfg.eval_every == 0 and update >= cfg.select_after * cfg.total_updates
                          or update == cfg.total_updates)
            if update % cfg.log_every == 0 or validating:
                guard.weights(update, learner.networks())
                probe_v = member.value(probe_x)
                guard.values(update, probe_v)
                row = {
                    "update": update,
                    "critic_loss": loss_sums[0].item() / loss_count,
                    "actor_loss": loss_sums[1].item() / loss_count,
                    "probe_value": probe_v.mean().item(),
                    **dict.fromkeys(columns, float("nan")),
                }
                loss_sums.zero_()
                loss_count = 0
                if validating:
                    key = (update,)
                    if validate is not None:
                        metrics = validate(member)
                        row.update(metrics)
                        key = rank(metrics, update)
                    if best is None or key > best:
                        best, best_update = key, update
                        best_state = learner.snapshot()
                rows.append(row)
                if validating:
                    now = time.perf_counter()
                    rate = (update - last_log_update) / max(now - last_log_time, 1e-9)
                    log(f"update {update}/{cfg.total_updates}  {rate:.0f} updates/s  "
                        + "  ".join(f"{k} {row[k]:.4g}" for k in ("critic_loss", "actor_loss", "probe_value",
                                                                  *columns)))
                    last_log_time, last_log_update = now, update
            if update >= cfg.total_updates:
                break
    wall = time.perf_counter() - start

    # The last update is always validated and is past select_after, so a checkpoint was chosen.
    learner.restore(best_state)
    log(f"selected update {best_update}: " + "  ".join(f"{k} {v:.4g}" for k, v in rows_at(rows, best_update).items()
                                                       if k in columns))
    history = pd.DataFrame(rows)
    member.info.update(
        seed=int(seed),
        config=dataclasses.asdict(cfg),
        selected_update=best_update,
        history=history.to_dict(orient="list"),
    )
    return TrainResult(member, history, best_update, wall, update / wall)


def rows_at(rows: list[dict], update: int) -> dict:
    """The training-log row of ``update``."""
    return next(r for r in rows if r["update"] == update)
