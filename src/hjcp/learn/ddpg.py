"""DDPG for the discounted HJ safety Q-function (the paper's eq. 1), batched over environments.

Read top to bottom: the backup target, the actor's objective and the
schedules, one update (``_Learner``), and the training loop with
validation-based checkpoint choice. The hyperparameters are ``DDPGConfig``
(``hjcp.learn.config``); the data collection and the replay buffer are
``hjcp.learn.replay``; the divergence guard is ``hjcp.learn.guard``.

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
from dataclasses import dataclass
from typing import Protocol

import pandas as pd
import torch
from torch import nn

from hjcp.core.protocols import Env
from hjcp.core.seeding import stream
from hjcp.learn.config import DDPGConfig
from hjcp.learn.guard import DivergenceGuard
from hjcp.learn.member import DDPGMember, build_networks
from hjcp.learn.networks import Critic
from hjcp.learn.replay import Batch, Collector, ReplayBuffer
from hjcp.learn.stopping import PLATEAU, StopRule
from hjcp.systems import check_env_hooks
# PROGRESS_EVERY_S: seconds between two progress lines, so that a run is never silent for longer.
from hjcp.core.progress import PROGRESS_EVERY_S, terminal_bar


def progress_line(update: int, cfg: DDPGConfig, elapsed: float, rate: float, last_validation: str) -> str:
    """One progress line: the update, its rate, the time so far and the most left to the cap, and the latest
    validation. With a stop rule the run can end sooner than the cap, so the time left is an upper bound."""
    left = (cfg.total_updates - update) / rate if rate > 0 else float("inf")
    bound = "at most " if cfg.stop_quality is not None else ""
    return (f"update {update:,}/{cfg.total_updates:,} ({update / cfg.total_updates:.0%})  {rate:.0f} updates/s  "
            f"{elapsed:.0f} s so far, {bound}{left:.0f} s to go  last validation: {last_validation}")


def backup_target(h_x: torch.Tensor, h_next: torch.Tensor, v_next: torch.Tensor, gamma: float) -> torch.Tensor:
    """The discounted safety backup, with failure next states valued at ``h(x')``."""
    v_next = torch.where(h_next <= 0, h_next, v_next)
    return (1 - gamma) * h_x + gamma * torch.minimum(h_x, v_next)


@dataclass
class TrainResult:
    member: DDPGMember  # the chosen checkpoint
    history: pd.DataFrame  # the CSV training log
    selected_update: int
    wall_s: float
    updates_per_s: float
    stop: dict  # hjcp.learn.stopping.StopRule.outcome: why and where training stopped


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
    """The injected validate step: metrics of the current networks, logged in ``columns`` of the training log;
    ``quality_column`` names the one that ``stop_quality`` is compared with."""

    columns: tuple[str, ...]
    quality_column: str

    def __call__(self, member: DDPGMember) -> dict[str, float]: ...


def best_success(metrics: dict[str, float], update: int) -> tuple:
    """The default checkpoint ranking: highest validation success, then lower violation, then later."""
    return (metrics["val_success"], -metrics["val_violation"], update)


def train(
    cfg: DDPGConfig,
    seed: int,
    env: Env,
    log: Callable[[str], None] = print,
    validate: Validator | None = None,
    rank: Callable[[dict[str, float], int], tuple] = best_success,
    on_row: Callable[[dict], None] | None = None,
    bar: bool = False,
) -> TrainResult:
    """Train one member with seed ``seed``; return the checkpoint that ``rank`` puts first.

    With ``stop_restarts``, a training that stops at a plateau below ``stop_quality`` (``PLATEAU``, not at the
    target and not at the budget) is followed by another from fresh streams of its own (``train-restart``,
    ``init-restart``: the seed and the attempt), at most ``stop_restarts`` times; the member is the attempt
    whose chosen checkpoint ``rank`` puts first, with its own log, and its outcome lists every attempt's. A
    training that reaches the target at its first attempt has the weights of one without restarts. The
    validations are the seed's at every attempt.
    """
    outcomes: list[dict] = []
    chosen = None
    wall = updates = 0.0
    for attempt in range(cfg.stop_restarts + 1):
        result, key = _attempt(cfg, seed, env, attempt, log, validate, rank, on_row, bar)
        outcomes.append(dict(result.stop))
        wall, updates = wall + result.wall_s, updates + result.wall_s * result.updates_per_s
        if chosen is None or key > chosen[1]:
            chosen = (result, key, attempt)
        if result.stop["reason"] != PLATEAU or attempt == cfg.stop_restarts:
            break
        log(f"member {seed}: attempt {attempt} stopped below its target at a plateau; training again from fresh "
            f"streams (attempt {attempt + 1} of at most {cfg.stop_restarts + 1})")
    result, _, attempt = chosen
    if cfg.stop_restarts:
        result.stop.update(attempt=attempt, attempts=outcomes)
        result.member.info["training_stop"] = result.stop
        if len(outcomes) > 1:
            log(f"member {seed}: kept attempt {attempt} of {len(outcomes)}")
    # the time and rate of every attempt together: what the member cost
    return dataclasses.replace(result, wall_s=wall, updates_per_s=updates / max(wall, 1e-9))


def _attempt(cfg: DDPGConfig, seed: int, env: Env, attempt: int, log, validate, rank, on_row, bar):
    """One training run of ``train``: attempt 0 on the seed's streams, a later one on restart streams of its
    own. Returns its result and the rank key of its chosen checkpoint.

    Every ``eval_every`` updates past ``select_after`` of the budget (and at the
    last one) ``validate`` scores the current networks, and the checkpoint that
    ``rank(metrics, update)`` orders highest becomes the member. Without a
    validator the last checkpoint is kept. With ``stop_quality`` set, training
    ends early by ``hjcp.learn.stopping.StopRule`` on the validator's
    ``quality_column``; the weights up to that update are those of a run
    without the rule. ``hjcp.pipeline.train_member.fit`` injects the
    workflow's validator and ranking, ``hjcp.pipeline.train_member.SELECTORS[cfg.select_by]``.
    ``on_row`` sees each row of the training log as soon as it is complete. Progress goes to ``log`` as a
    line every ``PROGRESS_EVERY_S`` seconds, or with ``bar`` (a terminal) to a tqdm bar instead.
    """
    device = torch.device(cfg.device)
    torch.set_num_threads(cfg.threads)
    # Weights that decay towards zero turn into denormals, which slow CPU float math several-fold.
    torch.set_flush_denormal(True)
    if attempt == 0:
        g_data, g_init = stream("train", seed, device=device), stream("init", seed, device=device)
    else:
        g_data = stream("train-restart", seed, attempt, device=device)
        g_init = stream("init-restart", seed, attempt, device=device)
    learner = _Learner(cfg, env, g_init, device)
    probe_x = env.sample_initial(cfg.probe_states, generator=stream("probe", seed, device=device))

    buffer = ReplayBuffer(cfg.buffer_size, env, device)
    collector = Collector(env, cfg, g_data)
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
    stop = StopRule(cfg.stop_quality, cfg.stop_patience, cfg.stop_plateau)
    if cfg.stop_quality is not None and getattr(validate, "quality_column", None) not in columns:
        raise ValueError("train.stop_quality needs a validate step that reports a quality column "
                         f"(got {type(validate).__name__})")
    stopping = False
    rows: list[dict] = []
    best: tuple | None = None
    best_state = None
    loss_sums = torch.zeros(2, device=device)
    loss_count = 0
    start = time.perf_counter()
    last_log_time, last_log_update = start, 0
    last_progress, last_validation = start, f"none yet (the first at update {_first_validation(cfg):,})"
    update = 0
    shown = _training_bar(cfg, seed) if bar else None
    while update < cfg.total_updates:
        now = time.perf_counter()
        if shown is not None:
            shown.update(update - shown.n)
        elif now - last_progress >= PROGRESS_EVERY_S:
            log(progress_line(update, cfg, now - start, update / max(now - start, 1e-9), last_validation))
            last_progress = now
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
                        if cfg.stop_quality is not None:
                            stopping = stop.observe(metrics[validate.quality_column], update)
                    if best is None or key > best:
                        best, best_update = key, update
                        best_state = learner.snapshot()
                rows.append(row)
                if on_row is not None:
                    on_row(row)
                if validating:
                    now = time.perf_counter()
                    rate = (update - last_log_update) / max(now - last_log_time, 1e-9)
                    log(f"update {update}/{cfg.total_updates}  {rate:.0f} updates/s  {now - start:.0f} s  "
                        + "  ".join(f"{k} {row[k]:.4g}" for k in ("critic_loss", "actor_loss", "probe_value",
                                                                  *columns)))
                    last_log_time, last_log_update = now, update
                    last_validation = f"update {update:,}: " + "  ".join(f"{k} {row[k]:.4g}" for k in columns)
                    if shown is not None:
                        shown.set_postfix_str("  ".join(f"{k} {row[k]:.3g}" for k in columns))
            if update >= cfg.total_updates or stopping:
                break
        if stopping:
            break
    wall = time.perf_counter() - start
    if shown is not None:
        shown.update(update - shown.n)
        shown.close()
    outcome = stop.outcome(update)
    log(StopRule.describe(outcome))

    # The last update is always validated and is past select_after, so a checkpoint was chosen.
    learner.restore(best_state)
    log(f"selected update {best_update}: " + "  ".join(f"{k} {v:.4g}" for k, v in rows_at(rows, best_update).items()
                                                       if k in columns))
    history = pd.DataFrame(rows)
    member.info.update(
        seed=int(seed),
        config=dataclasses.asdict(cfg),
        selected_update=best_update,
        training_stop=outcome,
        history=history.to_dict(orient="list"),
    )
    return TrainResult(member, history, best_update, wall, update / wall, outcome), best


def _training_bar(cfg: DDPGConfig, seed: int):
    return terminal_bar(cfg.total_updates, f"member {seed}", "updates")


def _first_validation(cfg: DDPGConfig) -> int:
    """The first update that is validated: the first multiple of eval_every at or past select_after."""
    first = math.ceil(cfg.select_after * cfg.total_updates / cfg.eval_every) * cfg.eval_every
    return min(max(first, cfg.eval_every), cfg.total_updates)


def rows_at(rows: list[dict], update: int) -> dict:
    """The training-log row of ``update``."""
    return next(r for r in rows if r["update"] == update)
