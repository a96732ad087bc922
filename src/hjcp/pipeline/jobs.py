"""What each workflow job runs, given paths and parameters (the scripts only unpack ``snakemake``).

Imports happen inside the jobs: a quantile or table job should not pay for
importing torch, and every job is a fresh process.
"""

from __future__ import annotations

import contextlib
import json
import traceback
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from hjcp.artifacts import (read_cells, read_certificate, read_joint_residuals,
                            read_quantile, read_scores, write_csv, write_csv_markdown, write_json)
from hjcp.core.device import pin_torch
from hjcp.core.progress import Progress


@contextlib.contextmanager
def job(snakemake, *, uses_torch: bool = False):
    """Send the job's output to its log; a job that ``uses_torch`` runs pinned to its rule's threads."""
    log_path = Path(snakemake.log[0])
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        if uses_torch:
            pin_torch(int(snakemake.threads))
        try:
            yield
        except BaseException:
            traceback.print_exc()
            raise


def train_job(seed: int, recipe: dict, config: dict, member_out, curve_out, *, threads: int, device: str,
              env: dict, selection: dict) -> None:
    """One member: ``recipe`` (the rule's tracked ``train`` parameter) with the config's logging-only keys, which
    are no parameter so that changing them reruns nothing, and the job's threads and device."""
    from hjcp.pipeline.config import training_recipe
    from hjcp.pipeline.provenance import logging_only
    from hjcp.pipeline.train_member import train_member

    train = {**recipe, **logging_only("train", training_recipe(config)), "threads": threads, "device": device}
    train_member(int(seed), train, member_out, csv=curve_out, env_options=env, selection=selection)


def calibrate_job(member_path, out_csv, *, seed: int, n_cal: int, horizon: int | None, env: dict, device: str,
                  fresh_csv=None, n_fresh: int | None = None) -> None:
    """Phase 1's calibration set of one member; with ``fresh_csv``, also its ``n_fresh`` fresh calibration-like
    states for the coverage audit's kind (a), so that the workflow loads torch and the member once for both."""
    from hjcp.safety.calibration import calibrate_seeded
    from hjcp.core.device import resolve_device
    from hjcp.learn.member import load_member
    from hjcp.systems import make_env

    if (fresh_csv is None) != (n_fresh is None):
        raise ValueError("fresh_csv and n_fresh go together: the fresh states' file and their number")
    member = load_member(member_path, resolve_device(device))
    with Progress(2, f"calibrate member {seed}", "phases", every_s=0) as progress:
        table = calibrate_seeded(make_env(env), member, n_cal, seed, horizon=horizon,
                                 on_phase=lambda done: progress.advance(note=done))
    write_csv(out_csv, table)
    print(f"member {seed}: {len(table)} calibration states, mean score {table.score.mean():.4f}")
    if fresh_csv is not None:
        _write_fresh(member, fresh_csv, seed=seed, n_fresh=n_fresh, env=env, horizon=horizon)


def quantile_job(calibration_csv, out_json, *, seed: int, alpha: float, n_cal: int | None = None) -> None:
    from hjcp.artifacts import quantile_record

    scores = read_scores(calibration_csv, n_cal)
    record = quantile_record(scores, alpha, seed)
    write_json(out_json, record)
    print(json.dumps(record))


def quantiles_job(inputs: Sequence[str], out_json, *, seed: int) -> None:
    """Gather one member's per-alpha quantiles, adding Lemma 1's Beta law of the conditional coverage."""
    from hjcp.artifacts import quantile_entry
    from hjcp.core.layout import alpha_label

    quantiles = {}
    for path in inputs:
        read_quantile(path)  # checks q_hat before it is gathered
        record = json.loads(Path(path).read_text())
        quantiles[alpha_label(record["alpha"])] = quantile_entry(record)
        n_cal = record["n_cal"]
    write_json(out_json, {"seed": int(seed), "n_cal": n_cal, "quantiles": quantiles})


def _seeded(controller: str, paths: Sequence[str]) -> dict[int, str]:
    from hjcp.evaluate.names import parse_controller

    seeds = parse_controller(controller).members
    if len(seeds) != len(paths):
        raise ValueError(f"{controller}: {len(seeds)} members but {len(paths)} files")
    return dict(zip(seeds, paths))


def _quantile_source(controller: str, paths: Sequence[str]):
    """A controller's quantile files as ``load_controller`` takes them: seed -> file in the paper's mode, else
    the one file of the ensemble and its mode."""
    from hjcp.evaluate.names import parse_controller

    if parse_controller(controller).quantiles_per_member:
        return _seeded(controller, paths)
    if len(paths) != 1:
        raise ValueError(f"{controller}: one ensemble quantile file expected, got {len(paths)}")
    return paths[0]


def ensemble_quantiles_job(calibrations: Sequence[str], joint_csv, out_json, *, seeds, mode: str, alpha: float,
                           n_cal=None) -> None:
    """One ensemble's quantiles in one calibration mode at one alpha (``hjcp.safety.modes``)."""
    from hjcp.safety.modes import quantile_record

    scores = [read_scores(p, n_cal) for p in calibrations]
    record = quantile_record(mode, seeds, scores, _joint_calibration_for(mode, joint_csv, seeds), alpha)
    write_json(out_json, record)
    print(json.dumps(record))


def evaluate_job(controller, members, quantiles, out_csv, *, alpha, trials, seed, env, device,
                 stream_name="evaluation") -> None:
    from hjcp.core.device import resolve_device
    from hjcp.evaluate.cells import run_cell
    from hjcp.evaluate.trials import TrialSet

    frame = run_cell(controller, _seeded(controller, members), _quantile_source(controller, quantiles),
                     trials=TrialSet(stream_name, trials, (seed,)), alpha=alpha, env_options=env,
                     device=resolve_device(device))
    _write_cell(out_csv, controller, alpha, frame)


def evaluate_primary_job(controller, members, quantiles, plan_json, out_csv, *, alpha, env, device) -> None:
    """One controller at one alpha on the primary family's own stream, whose size and seed its plan gives
    (``hjcp.evaluate.primary``)."""
    from hjcp.core.device import resolve_device
    from hjcp.evaluate.cells import run_cell
    from hjcp.evaluate.trials import TrialSet

    plan = json.loads(Path(plan_json).read_text())
    frame = run_cell(controller, _seeded(controller, members), _quantile_source(controller, quantiles),
                     trials=TrialSet.primary(int(plan["seed"]), int(plan["trials"])), alpha=alpha, env_options=env,
                     device=resolve_device(device))
    _write_cell(out_csv, controller, alpha, frame)


def _write_cell(out_csv, controller, alpha, frame) -> None:
    write_csv(out_csv, frame)
    print(f"{controller} alpha={alpha}: {int(frame.violated.sum())} violations, {int(frame.success.sum())} "
          f"successes, {int(frame.timed_out.sum())} timeouts in {len(frame)} trials")


def evaluate_controller_job(controller, members, quantiles, cells, *, trials, seed, env, device,
                            deployed=None) -> None:
    """One controller's cells at every alpha (``hjcp.evaluate.cells.run_cells``), from the files the workflow
    declares: its members, its quantile files at every alpha, its output cell at every alpha and, if given,
    the file of each cell's coverage (b) states. Which alpha a file is at is read from its name (the results
    layout, ``hjcp.core.layout``)."""
    from hjcp.core.device import resolve_device
    from hjcp.core.layout import by_alpha, one_by_alpha, same_alphas
    from hjcp.evaluate.cells import run_cells
    from hjcp.evaluate.trials import TrialSet

    quantiles, cells = by_alpha(quantiles), one_by_alpha(cells)
    deployed = None if deployed is None else one_by_alpha(deployed)
    alphas = same_alphas(controller, quantiles=quantiles, cells=cells, deployed=deployed)
    sources = {alpha: _quantile_source(controller, quantiles[alpha]) for alpha in alphas}
    items = run_cells(controller, _seeded(controller, members), sources, trials=TrialSet.evaluation(seed, trials),
                      env_options=env, device=resolve_device(device), deployed=deployed is not None)
    for alpha, item in zip(alphas, items):
        frame = item
        if deployed is not None:
            frame, states = item
            write_csv(deployed[alpha], states)
        _write_cell(cells[alpha], controller, alpha, frame)


def summary_job(cells: Sequence[str], out_csv, *, trials: int | None = None) -> None:
    from hjcp.evaluate.cells import summarize

    write_csv(out_csv, summarize(read_cells(cells, trials)))


def certify_job(controller, members, quantiles, out_csv, *, alpha, n_cert, delta, seed, env, device) -> None:
    from hjcp.core.device import resolve_device
    from hjcp.evaluate.certification import run_certification

    frame = run_certification(controller, _seeded(controller, members), _quantile_source(controller, quantiles),
                              alpha=alpha, n_cert=n_cert, delta=delta, seed=seed, env_options=env,
                              device=resolve_device(device))
    write_csv(out_csv, frame)
    print(frame.to_string(index=False))


def certify_summary_job(inputs: Sequence[str], out_csv, *, n_cert: Sequence[int] | None = None) -> None:
    write_csv(out_csv, pd.concat([read_certificate(p, n_cert) for p in inputs], ignore_index=True))


def known_answer_job(members: Sequence[str], quantiles: Sequence[str], cells: Sequence[str], nominal_cell, out_stem,
                     figure_stem, *, seeds, alpha, n_cal, horizon, trials, evaluation_seed, env, device) -> None:
    """The members against their system's known answer (``hjcp.evaluate.known_answer``): csv and md at ``out_stem``,
    and the safe sets' figure (``hjcp.report.figures.known_answer.safe_sets``) at ``figure_stem``, from the same grid values;
    ``n_cal`` calibration states, their V* rolled out over ``horizon`` steps, stand behind each quantile."""
    from hjcp.core.device import resolve_device
    from hjcp.evaluate.known_answer import grid_values, report, report_markdown, safe_set_slices
    from hjcp.learn.member import load_member
    from hjcp.report.figures.base import save
    from hjcp.report.figures.known_answer import safe_sets
    from hjcp.systems import make_env

    device = resolve_device(device)
    environment = make_env(env)
    loaded = {int(s): load_member(p, device) for s, p in zip(seeds, members)}
    qs = {int(s): read_quantile(p, alpha) for s, p in zip(seeds, quantiles)}
    read = {int(s): read_cells([p], trials) for s, p in zip(seeds, cells)}
    grids = grid_values(environment, loaded)
    table = report(environment, loaded, qs, read, read_cells([nominal_cell], trials), alpha=alpha, n_cal=n_cal,
                   horizon=horizon, trials=trials, evaluation_seed=evaluation_seed, grids=grids)
    markdown = report_markdown(table)
    write_csv_markdown(out_stem, table, markdown)
    print(markdown)
    slices = safe_set_slices(environment, loaded, grids)
    ious = dict(zip(table.member, table.iou_true))
    members_drawn = {s: (value, qs[s], ious[s]) for s, value in slices["values"].items()}
    save(safe_sets(slices["p"], slices["v"], slices["truth"], slices["grid_value"], members_drawn, alpha),
         figure_stem)


# -- coverage audit ------------------------------------------------------------------------------

def _write_fresh(member, out_csv, *, seed: int, n_fresh: int, env: dict, horizon: int | None = None) -> None:
    """Fresh calibration-like states of one member (their own streams) and their scores: coverage kind (a)."""
    from hjcp.safety.calibration import COVERAGE_STREAMS, calibrate_seeded
    from hjcp.systems import make_env

    table = calibrate_seeded(make_env(env), member, n_fresh, seed, horizon=horizon, streams=COVERAGE_STREAMS)
    write_csv(out_csv, table)
    print(f"member {seed}: {len(table)} fresh calibration-like states")


def joint_residuals_job(members: Sequence[str], out_csv, *, seeds, n_cal: int, n_fresh: int, env: dict,
                        device: str, horizon: int | None = None) -> None:
    """An ensemble's residuals ``V_j - V*_j`` at its own q = 0 switching states: ``n_cal`` for the joint
    calibration mode and ``n_fresh`` fresh ones for its coverage (a); one column ``r<seed>`` per member."""
    from hjcp.core.device import resolve_device
    from hjcp.learn.member import load_member
    from hjcp.safety.modes import residual_table
    from hjcp.systems import make_env

    device = resolve_device(device)
    loaded = [load_member(p, device) for p in members]
    write_csv(out_csv, residual_table(make_env(env), loaded, seeds, n_cal, n_fresh, device, horizon=horizon))


def _joint_calibration_for(mode: str, joint_csv, seeds):
    """The JointCalibration that ``mode`` calibrates on, from a ``joint_residuals`` file; None if it needs none."""
    from hjcp.safety.modes import joint_calibration
    from hjcp.safety.modes import mode as calibration_mode

    if not calibration_mode(mode).needs_joint:
        return None
    return joint_calibration(read_joint_residuals(joint_csv, seeds)["calibration"])


# -- risk-controlled alpha -----------------------------------------------------------------------

def risk_job(controller: str, members: Sequence[str], quantiles, cells, out_csv, *, epsilon, delta, n_cert,
             trials=None, env: dict, device: str) -> None:
    """Learn then Test for one policy on its evaluation cells (``cells``: alpha -> cell), then Phase 2 at the
    chosen alpha (``hjcp.evaluate.risk.policy_risk``). ``quantiles`` maps each alpha to its quantile files, as
    the evaluate job takes them."""
    from hjcp.core.device import resolve_device
    from hjcp.core.layout import same_alphas
    from hjcp.evaluate.cells import summarize
    from hjcp.evaluate.controllers import load_controller
    from hjcp.evaluate.names import parse_controller
    from hjcp.evaluate.risk import policy_risk
    from hjcp.systems import make_env

    spec = parse_controller(controller)
    alphas = same_alphas(controller, cells=cells, quantiles=quantiles)
    device = resolve_device(device)

    def controller_at(alpha):  # called once, at the chosen alpha
        return load_controller(spec, _seeded(controller, members), _quantile_source(controller, quantiles[alpha]),
                               env, device, alpha)[1]

    row = policy_risk(make_env(env), spec, summarize(read_cells([cells[a] for a in alphas], trials)), alphas,
                      controller_at, epsilon=epsilon, delta=delta, n_cert=n_cert, device=device)
    write_csv(out_csv, pd.DataFrame([row]))
    print(row)


def risk_jobs(members: Sequence[str], quantiles: Sequence[str], cells: Sequence[str], outs: Sequence[str],
              rollout_alphas=None, **options) -> None:
    """``risk_job`` for each policy whose output (``risk/<policy>.csv``) is among ``outs``, in their order, from
    the files the workflow declares once each: every policy's members, quantile files and evaluation cells.
    Whose and at which alpha each file is comes from its name (the results layout, ``hjcp.core.layout``)."""
    from hjcp.core.layout import by_alpha, parse_path
    from hjcp.evaluate.names import parse_controller
    from hjcp.safety.modes import MODES

    member_of = {parse_path(p).fields["seed"]: p for p in members}
    # Every policy is controlled over every alpha of the cells, one in a mode calibrated by rollouts over
    # rollout_alphas (None: every alpha), the alphas at which `all` runs it.
    cells_of = by_alpha(cells, "controller")
    quantile_of = {}
    for path in quantiles:
        found = parse_path(path)
        quantile_of[(found.fields.get("seed", found.fields.get("owner")), found.fields["alpha"])] = path
    for out_csv in outs:
        policy = parse_path(out_csv).fields["policy"]
        spec = parse_controller(policy)
        owners = spec.members if spec.quantiles_per_member else [spec.quantile_owner]
        expected = list(cells_of) if rollout_alphas is None or not MODES[spec.mode].closed_loop else \
            [float(a) for a in rollout_alphas]
        missing = [a for a in expected if policy not in cells_of.get(a, {})]
        if missing:
            raise ValueError(f"risk control of {policy}: no declared cell at alphas {missing}")
        try:
            policy_cells = {a: cells_of[a][policy] for a in expected}
            policy_quantiles = {a: [quantile_of[(o, a)] for o in owners] for a in policy_cells}
            policy_members = [member_of[s] for s in spec.members]
        except KeyError as missing:
            raise ValueError(f"risk control of {policy}: no declared file of {missing.args[0]}") from None
        risk_job(policy, policy_members, policy_quantiles, policy_cells, out_csv, **options)


def stem(path: str) -> str:
    """``results/tables/table1.csv`` -> ``results/tables/table1``: the files of one output share a stem."""
    return str(Path(path).with_suffix(""))
