"""Members and quantiles from the workflow's files, built into the controller a name asks for."""

from __future__ import annotations

from collections.abc import Mapping

from hjcp.artifacts import read_ensemble_quantiles, read_quantile

from hjcp.evaluate.names import ControllerSpec
from hjcp.safety.modes import PAPER_MODE


def build_controller(spec: ControllerSpec, members: Mapping[int, object], quantiles: Mapping[int, float], env):
    """The controller ``spec`` names: pi_nom, Algorithm 1 on one member, or Algorithm 2 on several."""
    from hjcp.safety.filters import EnsembleFilter, SwitchingFilter
    from hjcp.safety.strategies import STRATEGIES
    from hjcp.core.nominal import NominalController

    if spec.kind == "nominal":
        return NominalController(env)
    missing = [s for s in spec.members if s not in members or s not in quantiles]
    if missing:
        raise ValueError(f"{spec.name}: no member or quantile for seeds {missing}")
    if spec.kind == "member":
        (seed,) = spec.members
        return SwitchingFilter(members[seed], quantiles[seed], env=env)
    if spec.strategy not in STRATEGIES:
        raise ValueError(f"{spec.name}: unknown strategy {spec.strategy!r}")
    return EnsembleFilter([members[s] for s in spec.members], [quantiles[s] for s in spec.members],
                          spec.strategy, env=env)


def load_controller(spec: ControllerSpec, member_paths, quantile_paths, env_options, device, alpha=None):
    """``quantile_paths``: seed -> its member's quantile file, or, for an ensemble in a mode other than the
    paper's, the one file of that ensemble and mode at ``alpha`` (``hjcp.safety.modes.quantile_record``)."""
    env, members = load_members(member_paths, env_options, device)
    return env, build_controller(spec, members, read_quantiles(spec, quantile_paths, alpha), env)


def load_members(member_paths, env_options, device):
    from hjcp.learn.member import load_member
    from hjcp.systems import make_env

    return make_env(env_options), {int(s): load_member(p, device) for s, p in member_paths.items()}


def read_quantiles(spec, quantile_paths, alpha):
    if spec.mode == PAPER_MODE:
        return {int(s): read_quantile(p, alpha) for s, p in quantile_paths.items()}
    return read_ensemble_quantiles(quantile_paths, alpha, spec.members, spec.mode)
