"""Ensemble members: a learned V_theta and pi_safe, stored one checkpoint file per member."""

from __future__ import annotations

import io
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from hjcp.core.files import atomic_write
from hjcp.learn.networks import Actor, Critic, Normalizer
from hjcp.core.protocols import Env
from hjcp.systems import env_spec, make_env

FORMAT = "hjcp-member"
FORMAT_VERSION = 1
_REQUIRED = ("actor", "critic", "normalizer", "hidden_sizes", "gamma", "env", "config", "seed")


class MemberFileError(ValueError):
    """A member checkpoint that is missing, truncated, corrupt or not an hjcp member.

    The message names the file, the problem and the one fix there is: train the member again.
    """

    def __init__(self, path: str | os.PathLike, problem: str):
        super().__init__(f"{path}: {problem}. Train it again with hjcp train --out {path}, or delete it and rerun "
                         "snakemake (--forcerun train retrains every member)")
        self.path, self.problem = Path(path), problem

    def __reduce__(self):  # pickled with its two arguments, not its message, so that it unpickles whole
        return type(self), (self.path, self.problem)


class DDPGMember:
    """V(x) = Q(x, pi_safe(x)) and pi_safe(x) of one trained member, evaluated without gradients.

    Attributes: ``actor``, ``critic``, ``env`` (the environment it was trained
    on), ``gamma`` (its discount, also used to calibrate it), and ``info``
    (seed, config, versions and training metrics from its checkpoint).
    """

    def __init__(self, actor: Actor, critic: Critic, env: Env, gamma: float, info: dict | None = None):
        self.actor = actor.eval()
        self.critic = critic.eval()
        self.env = env
        self.gamma = float(gamma)
        self.info = dict(info or {})

    @property
    def device(self) -> torch.device:
        return next(self.actor.parameters()).device

    @torch.inference_mode()
    def value(self, x: torch.Tensor) -> torch.Tensor:
        # The input features are computed once for both networks when they share them.
        features = self.actor.normalizer(x)
        u = self.actor.from_features(features)
        if self.critic.normalizer is not self.actor.normalizer:
            features = self.critic.normalizer(x)
        return self.critic.from_features(features, u)

    @torch.inference_mode()
    def action(self, x: torch.Tensor) -> torch.Tensor:
        return self.actor(x)

    def to(self, device: str | torch.device) -> "DDPGMember":
        self.actor.to(device)
        self.critic.to(device)
        return self

    def __repr__(self) -> str:
        return f"DDPGMember(seed={self.info.get('seed')}, gamma={self.gamma:g})"


def build_networks(hidden_sizes, env: Env, generator: torch.Generator | None = None) -> tuple[Actor, Critic]:
    """Actor and critic for ``env``'s features and controls, sharing one normalizer; weights drawn from ``generator``."""
    normalizer = Normalizer(env.features, env.feature_dim)
    return (Actor(normalizer, hidden_sizes, env.action_dim, generator),
            Critic(normalizer, hidden_sizes, env.action_dim, generator))


def save_member(path: str | os.PathLike, member: DDPGMember, extra: dict[str, Any] | None = None) -> None:
    """Write ``member`` as one checkpoint file (atomically)."""
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "actor": {k: v.cpu() for k, v in member.actor.net.state_dict().items()},
        "critic": {k: v.cpu() for k, v in member.critic.net.state_dict().items()},
        "normalizer": {k: v.cpu() for k, v in member.actor.normalizer.state_dict().items()},
        "hidden_sizes": [m.out_features for m in member.actor.net if isinstance(m, torch.nn.Linear)][:-1],
        "gamma": member.gamma,
        "env": env_spec(member.env),
        **member.info,
        **(extra or {}),
    }
    # Serialise in memory: torch.save names the archive's root folder after the file it
    # writes, and a temporary file's random name would otherwise make the bytes differ.
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(buffer.getvalue()))


def read_checkpoint(path: str | os.PathLike) -> dict:
    """The raw checkpoint dictionary, after checking that it is a complete hjcp member file."""
    path = Path(path)
    if not path.is_file():
        raise MemberFileError(path, "no such member checkpoint")
    if not zipfile.is_zipfile(path):
        raise MemberFileError(path, "not an hjcp member checkpoint (not a torch zip archive; truncated or foreign)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, OSError) as exc:
        raise MemberFileError(path, f"truncated or corrupt member checkpoint ({exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise MemberFileError(path, f"not an hjcp member checkpoint (no '{FORMAT}' format tag)")
    if payload.get("format_version") != FORMAT_VERSION:
        raise MemberFileError(
            path, f"member format version {payload.get('format_version')!r}, this hjcp reads {FORMAT_VERSION}"
        )
    missing = [k for k in _REQUIRED if k not in payload]
    if missing:
        raise MemberFileError(path, f"member checkpoint lacks {missing}")
    return payload


def load_member(path: str | os.PathLike, device: str | torch.device = "cpu") -> DDPGMember:
    """Load a member checkpoint written by ``hjcp train``, on ``device``."""
    payload = read_checkpoint(path)
    try:
        env = make_env(payload["env"])
    except ValueError as exc:
        raise MemberFileError(path, f"its environment cannot be rebuilt ({exc})") from exc
    actor, critic = build_networks(payload["hidden_sizes"], env)
    try:
        actor.net.load_state_dict(payload["actor"])
        critic.net.load_state_dict(payload["critic"])
        actor.normalizer.load_state_dict(payload["normalizer"])
    except (RuntimeError, KeyError) as exc:
        raise MemberFileError(path, f"member weights do not match their stored shapes ({exc})") from exc
    for part in ("actor", "critic", "normalizer"):
        bad = sum(int((~torch.isfinite(t)).sum()) for t in payload[part].values() if t.is_floating_point())
        if bad:
            raise MemberFileError(path, f"the {part} holds {bad} non-finite weight(s); the member diverged")
    info = {k: v for k, v in payload.items() if k not in ("actor", "critic", "normalizer", "format", "format_version")}
    member = DDPGMember(actor, critic, env, payload["gamma"], info)
    return member.to(device)
