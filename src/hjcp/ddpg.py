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

import pandas as pd
import torch
from torch import nn

from hjcp.calibration import calibrate
from hjcp.conformal import conformal_quantile
from hjcp.env import Highway
from hjcp.filters import SwitchingFilter
from hjcp.member import DDPGMember, build_networks
from hjcp.networks import Critic
from hjcp.nominal import nominal_action
from hjcp.rollout import simulate
from hjcp.seeding import stream


# Training-only reset box: every ego position on the road, and the other two vehicles
# anywhere along the first 20 m, so that close encounters are in the data from the start.
WIDE_LOW = (0.0, 0.0, 0.5, 0.0, 0.0, 0.5, math.pi / 4, 1.6, 0.0, 0.5)
WIDE_HIGH = (1.0, 20.0, 2.0, 2.0, 20.0, 3.0, 3 * math.pi / 4, 2.0, 20.0, 1.5)


@dataclass
class DDPGConfig:
    """Every hyperparameter of a member's training; field names are the config's ``train:`` keys."""

    hidden_sizes: list[int] = field(default_factory=lambda: [256, 256])
    gamma: float = 0.99
    gamma_start: float | None = None  # if set, gamma rises linearly from this to `gamma` ...
    gamma_anneal_fraction: float = 0.5  # ... over this fraction of the updates
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    weight_decay: float = 0.0
    lr_schedule: str = "cosine"  # "constant" or "cosine" (decays to lr_final_fraction of the start)
    lr_final_fraction: float = 0.1
    tau: float = 0.005
    batch_size: int = 256
    buffer_size: int = 1_000_000
    n_envs: int = 64
    switching_fraction: float = 0.5  # share of environments that run the q = 0 switching rule
    switching_threshold_max: float = 3.0  # switching envs draw q ~ U[0, max] per episode (0: the paper's q = 0)
    wide_reset_fraction: float = 0.0  # share of resets drawn from WIDE_LOW..WIDE_HIGH, not the paper's box
    updates_per_step: int = 4  # gradient updates per batched environment step
    total_updates: int = 45_000
    warmup_steps: int = 250  # batched steps of nominal/random data before the first update
    exploration_noise: float = 0.1
    random_action_prob: float = 0.1
    grad_clip: float = 10.0  # max gradient norm; 0 disables clipping
    twin_critics: bool = False  # clipped double-Q (as in TD3): the target takes the min of two critics
    eval_every: int = 2_500  # updates between validations (and checkpoint candidates)
    eval_trials: int = 500
    eval_threshold: float = 0.0  # switching threshold q of the validation filter (when eval_alpha is null)
    eval_alpha: float | None = 0.06  # if set, validate at the calibrated q_hat(eval_alpha) instead
    eval_calibration: int = 1_000  # calibration trajectories behind that q_hat
    select_after: float = 0.3  # fraction of training before a checkpoint can be chosen
    log_every: int = 500  # updates between CSV log rows (logging only: hjcp.provenance.LOGGING_ONLY)
    probe_states: int = 1_000
    threads: int = 1
    device: str = "cpu"

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        positive_ints = ("batch_size", "buffer_size", "n_envs", "updates_per_step", "total_updates",
                         "eval_every", "eval_trials", "eval_calibration", "log_every", "probe_states", "threads")
        for name in positive_ints:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"train.{name} must be a positive integer, got {value!r}")
        if not isinstance(self.warmup_steps, int) or self.warmup_steps < 0:
            raise ValueError(f"train.warmup_steps must be a non-negative integer, got {self.warmup_steps!r}")
        if not self.hidden_sizes or any(not isinstance(h, int) or h < 1 for h in self.hidden_sizes):
            raise ValueError(f"train.hidden_sizes must be a list of positive integers, got {self.hidden_sizes!r}")
        if not 0 < self.gamma < 1:
            raise ValueError(f"train.gamma must be in (0, 1), got {self.gamma!r}")
        if self.eval_alpha is not None and not 0 < self.eval_alpha < 1:
            raise ValueError(f"train.eval_alpha must be in (0, 1) or null, got {self.eval_alpha!r}")
        if self.gamma_start is not None and not 0 < self.gamma_start < 1:
            raise ValueError(f"train.gamma_start must be in (0, 1) or null, got {self.gamma_start!r}")
        if not self.switching_threshold_max >= 0:
            raise ValueError(f"train.switching_threshold_max must be >= 0, got {self.switching_threshold_max!r}")
        for name in ("tau", "switching_fraction", "wide_reset_fraction", "gamma_anneal_fraction", "random_action_prob", "select_after", "lr_final_fraction"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"train.{name} must be in [0, 1], got {getattr(self, name)!r}")
        if self.lr_schedule not in ("constant", "cosine"):
            raise ValueError(f"train.lr_schedule must be 'constant' or 'cosine', got {self.lr_schedule!r}")
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"train.{name} must be positive, got {getattr(self, name)!r}")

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


class ReplayBuffer:
    """A ring buffer of ``(x, u, x')`` in preallocated tensors; h is recomputed from the states."""

    def __init__(self, capacity: int, device: torch.device):
        self.x = torch.empty((capacity, 10), device=device)
        self.u = torch.empty((capacity, 2), device=device)
        self.x_next = torch.empty((capacity, 10), device=device)
        self.capacity, self.size, self.cursor = capacity, 0, 0

    def add(self, x: torch.Tensor, u: torch.Tensor, x_next: torch.Tensor) -> None:
        idx = (torch.arange(x.shape[0], device=x.device) + self.cursor) % self.capacity
        self.x[idx], self.u[idx], self.x_next[idx] = x, u, x_next
        self.cursor = (self.cursor + x.shape[0]) % self.capacity
        self.size = min(self.size + x.shape[0], self.capacity)

    def sample(self, batch: int, generator: torch.Generator):
        idx = torch.randint(self.size, (batch,), generator=generator, device=generator.device)
        return self.x[idx], self.u[idx], self.x_next[idx]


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

    def __init__(self, env: Highway, cfg: DDPGConfig, generator: torch.Generator):
        self.env, self.cfg, self.g = env, cfg, generator
        n = cfg.n_envs
        self.low = torch.tensor(WIDE_LOW, device=generator.device)
        self.high = torch.tensor(WIDE_HIGH, device=generator.device)
        self.x = self._fresh(n)
        self.t = torch.zeros(n, dtype=torch.long, device=self.x.device)
        self.switching = torch.arange(n, device=self.x.device) < round(cfg.switching_fraction * n)
        self.threshold = self._thresholds(n)

    def _thresholds(self, n: int) -> torch.Tensor:
        return self.cfg.switching_threshold_max * torch.rand(n, generator=self.g, device=self.g.device)

    def _fresh(self, n: int) -> torch.Tensor:
        paper = self.env.sample_initial(n, generator=self.g)
        wide = self.low + (self.high - self.low) * torch.rand(n, 10, generator=self.g, device=self.g.device)
        use_wide = torch.rand(n, generator=self.g, device=self.g.device) < self.cfg.wide_reset_fraction
        return torch.where(use_wide[:, None], wide, paper)

    def step(self, actor: nn.Module | None, critic: nn.Module | None) -> tuple[torch.Tensor, ...]:
        x, cfg, g = self.x, self.cfg, self.g
        u_nom = nominal_action(x)
        random_u = torch.rand(x.shape[0], 2, generator=g, device=x.device) * 2 - 1
        if actor is None:  # warm-up: the switching share drives nominally, the rest at random
            u = torch.where(self.switching[:, None], u_nom, random_u)
        else:
            with torch.no_grad():
                u_safe = actor(x)
                x_pred = self.env.step(x, u_nom)
                nominal_ok = critic(x_pred, actor(x_pred)) - self.threshold > 0
                noise = cfg.exploration_noise * torch.randn(x.shape[0], 2, generator=g, device=x.device)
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


def _descend(opt: torch.optim.Optimizer, params: list, loss: torch.Tensor, clip: float) -> None:
    grads = torch.autograd.grad(loss, params)
    for p, gr in zip(params, grads):
        p.grad = gr
    if clip > 0:
        nn.utils.clip_grad_norm_(params, clip)
    opt.step()


def _gamma(cfg: DDPGConfig, update: int) -> float:
    if cfg.gamma_start is None:
        return cfg.gamma
    progress = min(update / max(cfg.gamma_anneal_fraction * cfg.total_updates, 1), 1.0)
    return cfg.gamma_start + (cfg.gamma - cfg.gamma_start) * progress


def _validate(env: Highway, member: DDPGMember, cfg: DDPGConfig, val_x0: torch.Tensor, seed: int) -> dict:
    """Algorithm 1 on held-out trials, at a fixed threshold or at the member's own calibrated q_hat."""
    q = cfg.eval_threshold
    if cfg.eval_alpha is not None:
        device = val_x0.device
        table = calibrate(env, member, cfg.eval_calibration,
                          initial_generator=stream("validation-calibration", seed, device=device),
                          pick_generator=stream("validation-pick", seed, device=device))
        q = conformal_quantile(table.score.to_numpy(), cfg.eval_alpha)
    out = simulate(env, SwitchingFilter(member, q, env=env), val_x0)
    return {"val_q": q, "val_violation": out.violated.float().mean().item(),
            "val_success": out.success.float().mean().item()}


def _lr_factor(cfg: DDPGConfig, update: int) -> float:
    if cfg.lr_schedule == "constant":
        return 1.0
    progress = min(update / cfg.total_updates, 1.0)
    return cfg.lr_final_fraction + (1 - cfg.lr_final_fraction) * 0.5 * (1 + math.cos(math.pi * progress))


def train(
    cfg: DDPGConfig,
    seed: int,
    env: Highway | None = None,
    log: Callable[[str], None] = print,
) -> TrainResult:
    """Train one member with seed ``seed``; return the checkpoint chosen on held-out validation.

    Every ``eval_every`` updates the current networks drive Algorithm 1 on
    ``eval_trials`` held-out initial states, at ``q = eval_threshold`` or, when
    ``eval_alpha`` is set, at the q_hat(eval_alpha) of a calibration on their own
    held-out stream (the deployed metric); past
    ``select_after`` of the budget the checkpoint with the highest validation
    success rate (ties: lower violation, then later) becomes the member.
    """
    env = env or Highway()
    device = torch.device(cfg.device)
    torch.set_num_threads(cfg.threads)
    # Weights that decay towards zero turn into denormals, which slow CPU float math several-fold.
    torch.set_flush_denormal(True)
    g_init = stream("init", seed, device=device)
    g_data = stream("train", seed, device=device)
    g_val = stream("validation", seed, device=device)
    g_probe = stream("probe", seed, device=device)

    actor, critic = build_networks(cfg.hidden_sizes, g_init)
    critics = [critic]
    if cfg.twin_critics:
        critics.append(Critic(actor.normalizer, cfg.hidden_sizes, g_init))
    actor.to(device), [c.to(device) for c in critics]
    actor_target, critic_targets = copy.deepcopy((actor, critics))
    actor_params = list(actor.net.parameters())
    critic_params = [p for c in critics for p in c.net.parameters()]
    actor_opt = torch.optim.AdamW(actor_params, lr=cfg.actor_lr, weight_decay=cfg.weight_decay)
    critic_opt = torch.optim.AdamW(critic_params, lr=cfg.critic_lr, weight_decay=cfg.weight_decay)
    online = actor_params + critic_params
    target = list(actor_target.net.parameters()) + [p for c in critic_targets for p in c.net.parameters()]

    val_x0 = env.sample_initial(cfg.eval_trials, generator=g_val)
    probe_x = env.sample_initial(cfg.probe_states, generator=g_probe)
    buffer = ReplayBuffer(cfg.buffer_size, device)
    collector = _Collector(env, cfg, g_data)
    for _ in range(cfg.warmup_steps):
        buffer.add(*collector.step(None, None))
    if buffer.size == 0:
        buffer.add(*collector.step(None, None))
    actor.normalizer.fit(buffer.x[: buffer.size])
    guard = DivergenceGuard(seed, torch.cat((env.margin(buffer.x[: buffer.size]),
                                             env.margin(buffer.x_next[: buffer.size]))), len(critics))
    for module in [actor_target, *critic_targets]:
        module.normalizer.load_state_dict(actor.normalizer.state_dict())

    member = DDPGMember(actor, critic, env, cfg.gamma)
    rows: list[dict] = []
    best: tuple | None = None
    best_state = None
    loss_sums = torch.zeros(2, device=device)
    loss_count = 0
    start = time.perf_counter()
    last_log_time, last_log_update = start, 0
    update = 0
    while update < cfg.total_updates:
        buffer.add(*collector.step(actor, critic))
        for _ in range(cfg.updates_per_step):
            factor = _lr_factor(cfg, update)
            for opt, lr in ((actor_opt, cfg.actor_lr), (critic_opt, cfg.critic_lr)):
                for group in opt.param_groups:
                    group["lr"] = lr * factor
            x, u, x_next = buffer.sample(cfg.batch_size, g_data)
            with torch.no_grad():
                u_next = actor_target(x_next)
                v_next = torch.stack([c(x_next, u_next) for c in critic_targets]).min(0).values
                y = backup_target(env.margin(x), env.margin(x_next), v_next, _gamma(cfg, update))
            critic_loss = sum(nn.functional.mse_loss(c(x, u), y) for c in critics)
            _descend(critic_opt, critic_params, critic_loss, cfg.grad_clip)
            # Gradients for the actor only: the critic's weight gradients would be thrown away.
            actor_loss = -critic(x, actor(x)).mean()
            _descend(actor_opt, actor_params, actor_loss, cfg.grad_clip)
            guard.losses(update + 1, critic_loss, actor_loss)
            with torch.no_grad():
                torch._foreach_lerp_(target, online, cfg.tau)
                loss_sums += torch.stack((critic_loss, actor_loss))
            loss_count += 1
            update += 1

            if update % cfg.log_every == 0 or update % cfg.eval_every == 0 or update == cfg.total_updates:
                guard.weights(update, {"actor": actor.net, **{f"critic {i + 1}": c.net for i, c in enumerate(critics)}})
                probe_v = member.value(probe_x)
                guard.values(update, probe_v)
                row = {
                    "update": update,
                    "critic_loss": loss_sums[0].item() / loss_count,
                    "actor_loss": loss_sums[1].item() / loss_count,
                    "probe_value": probe_v.mean().item(),
                    "val_q": float("nan"),
                    "val_violation": float("nan"),
                    "val_success": float("nan"),
                }
                loss_sums.zero_()
                loss_count = 0
                if update % cfg.eval_every == 0 or update == cfg.total_updates:
                    row.update(_validate(env, member, cfg, val_x0, seed))
                    key = (row["val_success"], -row["val_violation"], update)
                    if update >= cfg.select_after * cfg.total_updates and (best is None or key > best):
                        best = key
                        best_state = copy.deepcopy((actor.net.state_dict(), critic.net.state_dict()))
                rows.append(row)
                now = time.perf_counter()
                if update % cfg.eval_every == 0 or update == cfg.total_updates:
                    rate = (update - last_log_update) / max(now - last_log_time, 1e-9)
                    log(
                        f"update {update}/{cfg.total_updates}  {rate:.0f} updates/s  "
                        f"critic_loss {row['critic_loss']:.4f}  actor_loss {row['actor_loss']:.3f}  "
                        f"probe_V {row['probe_value']:.3f}  val_q {row['val_q']:.3f}  "
                        f"val_violation {row['val_violation']:.3f}  "
                        f"val_success {row['val_success']:.3f}"
                    )
                    last_log_time, last_log_update = now, update
            if update >= cfg.total_updates:
                break
    wall = time.perf_counter() - start

    # The last update is always validated and is past select_after, so a checkpoint was chosen.
    actor.net.load_state_dict(best_state[0])
    critic.net.load_state_dict(best_state[1])
    selected = int(best[2])
    log(f"selected update {selected}: val_success {best[0]:.3f}  val_violation {-best[1]:.3f}")
    history = pd.DataFrame(rows)
    member.info.update(
        seed=int(seed),
        config=dataclasses.asdict(cfg),
        selected_update=selected,
        history=history.to_dict(orient="list"),
    )
    return TrainResult(member, history, selected, wall, update / wall)
