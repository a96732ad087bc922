"""The jobs on an ensemble's own states: closed-loop calibration, the coverage audit, and every subset.

Split from ``hjcp.pipeline.jobs`` (the per-member and per-cell jobs, and ``job`` itself) by what they load:
several members at once and their joint residuals.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from hjcp.artifacts import (artifact_error, read_ensemble_quantiles, read_joint_residuals, read_scores, read_table,
                            write_csv, write_json)
from hjcp.core.layout import by_alpha, one_by_alpha, parse_path, same_alphas


def closed_loop_job(members: Sequence[str], calibrations: Sequence[str], joint_csv, outs, *, seeds, settings: dict,
                    mode: str = "closed_loop", horizon=None, n_cal=None, env: dict, device: str) -> None:
    """One member's or the ensemble's closed-loop quantiles at the alpha of each file of ``outs``."""
    from hjcp.core.device import resolve_device
    from hjcp.learn.member import load_member
    from hjcp.safety.closed_loop import ClosedLoopSettings, closed_loop_quantiles
    from hjcp.safety.modes import joint_calibration
    from hjcp.systems import make_env

    device = resolve_device(device)
    outs = one_by_alpha(outs)
    loaded = {int(s): load_member(p, device) for s, p in zip(seeds, members)}
    scores = read_scores(calibrations[0], n_cal) if len(seeds) == 1 else None
    joint = joint_calibration(read_joint_residuals(joint_csv, seeds)["calibration"]) if len(seeds) > 1 else None
    records = closed_loop_quantiles(make_env(env), loaded, list(outs), ClosedLoopSettings.from_config(settings),
                                    mode=mode, scores=scores, joint=joint, horizon=horizon, device=device)
    for alpha, record in records.items():
        write_json(outs[alpha], record)
        print(json.dumps(record))


def coverage_audit_job(members: Sequence[str], calibrations: Sequence[str], fresh: Sequence[str], joint_csv,
                       deployed: Sequence[str], outs: Sequence[str], *, seeds, strategies, modes=None, n_cal=None,
                       env: dict, device: str, stored: Sequence[str] = (), horizon=None,
                       paper_rows: bool = True, rollout_alphas=None) -> None:
    """The coverage audit at the alpha of each file of ``outs`` (``hjcp.evaluate.coverage.audit``): members, and
    the full ensemble in every mode. ``deployed`` holds the (b) states that each policy's evaluate job wrote at
    each alpha, for every policy of ``hjcp.evaluate.coverage.audit_policies``, and ``stored`` the quantile files
    of the modes calibrated by rollouts; whose and at which alpha each file is comes from its name (the results
    layout, ``hjcp.core.layout``). The modes calibrated by rollouts are audited at ``rollout_alphas`` only (None:
    at every alpha), the alphas at which `all` runs them. One ``SafeReturns`` serves every alpha, so each
    member's V* of a state is computed once."""
    from hjcp.core.device import resolve_device
    from hjcp.evaluate.coverage import SafeReturns, audit, audit_policies, deployment_columns, deployment_from_frame
    from hjcp.safety.modes import MODES, fixed_modes, joint_calibration
    from hjcp.learn.member import load_member
    from hjcp.systems import make_env

    device = resolve_device(device)
    environment = make_env(env)
    outs, deployed, stored = one_by_alpha(outs), by_alpha(deployed, "controller"), by_alpha(stored, "owner")
    alphas = same_alphas("the coverage audit", outs=outs, deployed=deployed)
    modes = fixed_modes() if modes is None else list(modes)
    at_every_alpha = None if rollout_alphas is None else {float(a) for a in rollout_alphas}

    def modes_at(alpha):
        found = [m for m in modes if not MODES[m].closed_loop or at_every_alpha is None or alpha in at_every_alpha]
        if not found and not paper_rows:
            where = "every alpha" if at_every_alpha is None else f"alphas {sorted(at_every_alpha)} only"
            raise ValueError(f"the coverage audit has no policy at alpha {alpha:g}: its modes {modes} are audited "
                             f"at {where}")
        return found

    missing = {a: sorted(set(audit_policies(seeds, strategies, modes_at(a), paper_rows)) - set(deployed[a]))
               for a in alphas}
    missing = {a: names for a, names in missing.items() if names}
    if missing:
        raise ValueError(f"the coverage audit has no deployment states of {missing} (alpha -> policies)")
    loaded = {int(s): load_member(p, device) for s, p in zip(seeds, members)}
    scores = {int(s): read_scores(p, n_cal) for s, p in zip(seeds, calibrations)}
    fresh_scores = {int(s): read_scores(p, rule="calibrate") for s, p in zip(seeds, fresh)}
    parts = read_joint_residuals(joint_csv, seeds)
    joint = joint_calibration(parts["calibration"])
    v_star = SafeReturns(environment, horizon)

    def stored_quantiles(spec, alpha):
        files = stored.get(alpha, {})
        name = spec.quantile_owner
        if name not in files:
            raise ValueError(f"the coverage audit has no quantile file of {name} at alpha {alpha:g}")
        path = files[name]
        qs = read_ensemble_quantiles(path, alpha, spec.members, spec.mode)
        states = json.loads(Path(path).read_text())["closed_loop"]["calibration_states"]
        return [qs[s] for s in spec.members], 0 if states is None else int(states)  # 0: a fixed, tested bound

    for alpha in alphas:
        paths, out_csv = deployed[alpha], outs[alpha]

        def states_of(name, paths=paths):
            frame = read_table(paths[name], deployment_columns(environment.state_dim), "evaluate")
            try:
                return deployment_from_frame(frame, environment.state_dim, device)
            except ValueError as exc:  # a value that is not a number
                raise artifact_error(paths[name], str(exc), "evaluate") from exc

        rows = audit(environment, loaded, scores, fresh_scores, alpha, states_of, joint=joint,
                     fresh_residuals=parts["fresh"], strategies=strategies, modes=modes_at(alpha), v_star=v_star,
                     stored=stored_quantiles, paper_rows=paper_rows)
        write_csv(out_csv, pd.DataFrame(rows))
        print(f"alpha {alpha:g}:")
        print(pd.DataFrame(rows).round(4).to_string(index=False))
    print(f"V* of {v_star.computed} states for {v_star.asked} (b) states")


def subset_cells_job(members: Sequence[str], calibrations: Sequence[str], out_csv, *, seeds, size: int, last: int,
                     alpha: float, trials: int, evaluation_seed: int, strategies, n_joint: int, modes=None,
                     n_cal=None, env: dict, device: str, joint_csvs: Sequence[str] = (), horizon=None,
                     cells: Sequence[str] = ()) -> None:
    """Algorithm 2 for every subset of ``size`` of the members ``seeds`` whose highest seed is ``last``
    (``hjcp.evaluate.subsets.subsets_of_job``), in every mode and strategy, on the evaluation trials.
    ``joint_csvs`` are the joint residuals the run already has for a subset (the full ensemble's), so that it
    is calibrated jointly on the same states here as everywhere else in the run; ``cells`` are the evaluate
    stage's cells at ``alpha`` of some of these ensembles, which are read, not run again."""
    from hjcp.core.device import resolve_device
    from hjcp.evaluate.names import parse_subset
    from hjcp.safety.modes import fixed_modes, joint_calibration
    from hjcp.evaluate.trials import TrialSet
    from hjcp.learn.member import load_member
    from hjcp.evaluate.subsets import evaluate_subsets, known_outcomes, subsets_of_job
    from hjcp.systems import make_env

    cells = {parse_path(p).fields["controller"]: p for p in cells}
    device = resolve_device(device)
    environment = make_env(env)
    loaded = {int(s): load_member(p, device) for s, p in zip(seeds, members)}
    scores = {int(s): read_scores(p, n_cal) for s, p in zip(seeds, calibrations)}
    chosen = subsets_of_job(seeds, size, last)
    joints = {}
    for path in joint_csvs:
        subset = parse_subset(parse_path(path).fields["subset"])
        joints[subset] = joint_calibration(read_joint_residuals(path, subset)["calibration"])
    x0 = TrialSet.evaluation(evaluation_seed, trials).initial_states(environment, device)
    known = known_outcomes({c: read_table(p, ("trial", "alpha", "violated", "success"), "evaluate")
                            for c, p in cells.items()}, alpha, trials)
    table = evaluate_subsets(environment, loaded, scores, chosen, alpha, x0, strategies=strategies,
                             modes=list(modes or fixed_modes()), n_joint=n_joint, joints=joints, horizon=horizon,
                             known=known)
    print(f"read {len(known)} cells from the evaluate stage: {', '.join(sorted(cells))}")
    write_csv(out_csv, table)
    print(table.round(4).to_string(index=False))


def draw_cells_job(members: Sequence[str], calibrations: Sequence[str], out_csv, *, seeds, draws, alpha: float,
                   trials: int, evaluation_seed: int, strategies, modes, n_joint: int, closed_loop: dict,
                   n_cal=None, horizon=None, env: dict, device: str) -> None:
    """Algorithm 2 for each draw of ``draws`` (tuples of ``seeds``), in every mode and strategy, on the
    evaluation trials (``hjcp.evaluate.draws``)."""
    from hjcp.core.device import resolve_device
    from hjcp.evaluate.subsets import evaluate_subsets
    from hjcp.evaluate.trials import TrialSet
    from hjcp.learn.member import load_member
    from hjcp.safety.closed_loop import ClosedLoopSettings
    from hjcp.systems import make_env

    device = resolve_device(device)
    environment = make_env(env)
    loaded = {int(s): load_member(p, device) for s, p in zip(seeds, members)}
    scores = {int(s): read_scores(p, n_cal) for s, p in zip(seeds, calibrations)}
    chosen = [tuple(int(s) for s in draw) for draw in draws]
    x0 = TrialSet.evaluation(evaluation_seed, trials).initial_states(environment, device)
    table = evaluate_subsets(environment, loaded, scores, chosen, alpha, x0, strategies=strategies, modes=list(modes),
                             n_joint=n_joint, horizon=horizon,
                             closed_loop=ClosedLoopSettings.from_config(closed_loop))
    write_csv(out_csv, table)
    print(table.drop(columns=["violated_trials", "success_trials"]).round(4).to_string(index=False))


def _tested_threshold(path, alpha: float, seeds: Sequence[int]) -> float:
    """A ``closed_loop_tested`` record's threshold: one member's q, or an ensemble's multiplier of its scales."""
    qs = read_ensemble_quantiles(path, alpha, seeds, "closed_loop_tested")
    if len(seeds) == 1:
        return qs[int(seeds[0])]
    multiplier = json.loads(Path(path).read_text()).get("closed_loop", {}).get("multiplier")
    if multiplier is None:
        raise artifact_error(path, "holds no closed_loop multiplier", "closed_loop_quantiles")
    return float("inf") if multiplier == "inf" else float(multiplier)


def adaptive_job(members: Sequence[str], calibrations: Sequence[str], quantiles: Sequence[str], tested: Sequence[str],
                 joint_csv, out_csv, *, seeds, alpha: float, settings: dict, shift_name: str, shift: dict,
                 n_cal=None, horizon=None, env: dict, device: str) -> None:
    """One distribution's sequences (``hjcp.evaluate.adaptive.adaptive_sequences``): every member and the full
    ensemble in the adaptive mode and in the fixed modes, on the same trials. ``calibrations`` give each member's
    scale (its residuals' standard deviation), ``quantiles`` are the members' quantile files at ``alpha`` in the
    paper's mode, ``tested`` the ``closed_loop_tested`` files of each member
    and of the full ensemble at ``alpha`` (whose each is comes from its name)."""
    from hjcp.artifacts import read_calibration, read_quantile
    from hjcp.core.device import resolve_device
    from hjcp.evaluate.adaptive import adaptive_sequences, shift_env
    from hjcp.evaluate.names import parse_owner
    from hjcp.learn.member import load_member
    from hjcp.safety.adaptive import AdaptiveSettings
    from hjcp.safety.modes import joint_calibration

    device = resolve_device(device)
    seeds = [int(s) for s in seeds]
    environment, sample = shift_env(env, shift)
    loaded = {s: load_member(p, device) for s, p in zip(seeds, members)}
    paper = {s: read_quantile(p, alpha) for s, p in zip(seeds, quantiles)}
    scales = {}
    for s, path in zip(seeds, calibrations):
        table = read_calibration(path, n_cal)
        scales[s] = max(float(np.std(table.v_theta.to_numpy() - table.v_star.to_numpy())), 1e-6)  # as joint sigma_j
    thresholds = {}
    for path in tested:
        owner = parse_path(path).fields["owner"].removesuffix("_closed_loop_tested")
        kind, owner_seeds = parse_owner(owner)
        thresholds[owner if kind == "member" else "ensemble"] = _tested_threshold(path, alpha, owner_seeds)
    joint = joint_calibration(read_joint_residuals(joint_csv, seeds)["calibration"]) if len(seeds) > 1 else None
    section = {k: v for k, v in settings.items() if k in ("step", "batch", "trials")}
    table = adaptive_sequences(environment, sample, loaded, paper, scales, thresholds, joint, alpha,
                               AdaptiveSettings(**section), shift=shift_name, seed=int(settings.get("seed", 0)),
                               device=device, horizon=horizon)
    write_csv(out_csv, table)
    released = table[table.released]
    print(released.groupby(["controller", "mode"], sort=False).error.mean().rename("miscoverage").round(4)
          .to_string())
