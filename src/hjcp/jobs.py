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

import numpy as np
import pandas as pd

from hjcp.io import (artifact_error, read_cells, read_certificate, read_quantile, read_scores, read_table, write_csv,
                     write_csv_markdown, write_json)


TORCH_RULES = {"train", "calibrate", "evaluate", "evaluate_nominal", "evaluate_selection", "certify", "fig4_env",
               "known_answer", "joint_residuals", "coverage_audit", "risk", "subset_cells"}


# Every workflow rule that runs torch has `threads: 1`; `hjcp train|calibrate|evaluate|certify` pin the same.
JOB_THREADS = 1


def pin_torch(threads: int = JOB_THREADS) -> None:
    """The numerics every job runs under. A matmul's reduction order follows the thread count, and denormals
    change results where they occur, so a job run by hand must pin both, as the workflow does, to give its bytes."""
    import torch

    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)


@contextlib.contextmanager
def job(snakemake):
    """Send the job's output to its log and pin torch to the rule's threads."""
    log_path = Path(snakemake.log[0])
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        if snakemake.rule in TORCH_RULES:
            pin_torch(int(snakemake.threads))
        try:
            yield
        except BaseException:
            traceback.print_exc()
            raise


def calibrate_job(member_path, out_csv, *, seed: int, n_cal: int, horizon: int | None, env: dict, device: str,
                  fresh_csv=None, n_fresh: int | None = None) -> None:
    """Phase 1's calibration set of one member; with ``fresh_csv``, also its ``n_fresh`` fresh calibration-like
    states for the coverage audit's kind (a), so that the workflow loads torch and the member once for both."""
    from hjcp.calibration import calibrate_seeded
    from hjcp.config import resolve_device
    from hjcp.member import load_member
    from hjcp.systems import make_env

    if (fresh_csv is None) != (n_fresh is None):
        raise ValueError("fresh_csv and n_fresh go together: the fresh states' file and their number")
    member = load_member(member_path, resolve_device(device))
    table = calibrate_seeded(make_env(env), member, n_cal, seed, horizon=horizon)
    write_csv(out_csv, table)
    print(f"member {seed}: {len(table)} calibration states, mean score {table.score.mean():.4f}")
    if fresh_csv is not None:
        _write_fresh(member, fresh_csv, seed=seed, n_fresh=n_fresh, env=env)


def quantile_job(calibration_csv, out_json, *, seed: int, alpha: float, n_cal: int | None = None) -> None:
    from hjcp.conformal import quantile_record

    scores = read_scores(calibration_csv, n_cal)
    record = quantile_record(scores, alpha, seed)
    write_json(out_json, record)
    print(json.dumps(record))


def quantiles_job(inputs: Sequence[str], out_json, *, seed: int) -> None:
    """Gather one member's per-alpha quantiles, adding Lemma 1's Beta law of the conditional coverage."""
    from hjcp.conformal import quantile_entry
    from hjcp.evaluation import alpha_label

    quantiles = {}
    for path in inputs:
        read_quantile(path)  # checks q_hat before it is gathered
        record = json.loads(Path(path).read_text())
        quantiles[alpha_label(record["alpha"])] = quantile_entry(record)
        n_cal = record["n_cal"]
    write_json(out_json, {"seed": int(seed), "n_cal": n_cal, "quantiles": quantiles})


def _seeded(controller: str, paths: Sequence[str]) -> dict[int, str]:
    from hjcp.evaluation import parse_controller

    seeds = parse_controller(controller).members
    if len(seeds) != len(paths):
        raise ValueError(f"{controller}: {len(seeds)} members but {len(paths)} files")
    return dict(zip(seeds, paths))


def _quantile_source(controller: str, paths: Sequence[str]):
    """A controller's quantile files as ``load_controller`` takes them: seed -> file in the paper's mode, else
    the one file of the ensemble and its mode."""
    from hjcp.evaluation import parse_controller

    if parse_controller(controller).quantiles_per_member:
        return _seeded(controller, paths)
    if len(paths) != 1:
        raise ValueError(f"{controller}: one ensemble quantile file expected, got {len(paths)}")
    return paths[0]


def ensemble_quantiles_job(calibrations: Sequence[str], joint_csv, out_json, *, seeds, mode: str, alpha: float,
                           n_cal=None) -> None:
    """One ensemble's quantiles in one calibration mode at one alpha (``hjcp.ensemble_calibration``)."""
    from hjcp.ensemble_calibration import quantile_record

    scores = [read_scores(p, n_cal) for p in calibrations]
    record = quantile_record(mode, seeds, scores, _joint_calibration_for(mode, joint_csv, seeds), alpha)
    write_json(out_json, record)
    print(json.dumps(record))


def evaluate_job(controller, members, quantiles, out_csv, *, alpha, trials, seed, env, device,
                 stream_name="evaluation") -> None:
    from hjcp.config import resolve_device
    from hjcp.evaluation import run_cell

    frame = run_cell(controller, _seeded(controller, members), _quantile_source(controller, quantiles),
                     trials=trials, seed=seed, alpha=alpha, env_options=env, device=resolve_device(device),
                     stream_name=stream_name)
    _write_cell(out_csv, controller, alpha, frame)


def _write_cell(out_csv, controller, alpha, frame) -> None:
    write_csv(out_csv, frame)
    print(f"{controller} alpha={alpha}: {int(frame.violated.sum())} violations, {int(frame.success.sum())} "
          f"successes, {int(frame.timed_out.sum())} timeouts in {len(frame)} trials")


def _quantile_sources(controller: str, quantiles: Sequence[str], alphas: Sequence[float]) -> dict:
    """``alpha -> quantile source`` from a list holding each alpha's quantile files in turn, as many for each."""
    quantiles = list(quantiles)
    if not alphas or len(quantiles) % len(alphas):
        raise ValueError(f"{controller}: {len(quantiles)} quantile files do not split evenly over the "
                         f"{len(alphas)} alphas {list(alphas)}")
    per_alpha = len(quantiles) // len(alphas)
    sources = {a: _quantile_source(controller, quantiles[i * per_alpha:(i + 1) * per_alpha])
               for i, a in enumerate(alphas)}
    if len(sources) != len(alphas):
        raise ValueError(f"{controller}: an alpha is listed twice in {list(alphas)}")
    return sources


def evaluate_controller_job(controller, members, quantiles, outs, *, alphas, trials, seed, env, device,
                            deployed_outs: Sequence[str] | None = None) -> None:
    """One controller's cells at every alpha of ``alphas``, written to ``outs`` in that order; ``quantiles``
    lists each alpha's quantile files in turn (``evaluate_job``'s per alpha, as many for each). With
    ``deployed_outs``, each cell's coverage (b) states go there (``hjcp.evaluation.run_cells``)."""
    from hjcp.config import resolve_device
    from hjcp.evaluation import run_cells

    alphas, outs = [float(a) for a in alphas], list(outs)
    if len(outs) != len(alphas) or (deployed_outs is not None and len(deployed_outs) != len(alphas)):
        raise ValueError(f"{controller}: {len(alphas)} alphas but {len(outs)} output cells"
                         + ("" if deployed_outs is None else f" and {len(deployed_outs)} deployment-state files")
                         + " (one of each per alpha)")
    sources = _quantile_sources(controller, quantiles, alphas)
    items = run_cells(controller, _seeded(controller, members), sources, trials=trials, seed=seed,
                      env_options=env, device=resolve_device(device), deployed=deployed_outs is not None)
    for i, (alpha, out_csv) in enumerate(zip(alphas, outs)):
        if deployed_outs is None:
            frame = items[i]
        else:
            frame, states = items[i]
            write_csv(deployed_outs[i], states)
        _write_cell(out_csv, controller, alpha, frame)


def summary_job(cells: Sequence[str], out_csv, *, trials: int | None = None) -> None:
    from hjcp.evaluation import summarize

    write_csv(out_csv, summarize(read_cells(cells, trials)))


def certify_job(controller, members, quantiles, out_csv, *, alpha, n_cert, delta, seed, env, device) -> None:
    from hjcp.config import resolve_device
    from hjcp.certification import run_certification

    frame = run_certification(controller, _seeded(controller, members), _quantile_source(controller, quantiles),
                              alpha=alpha, n_cert=n_cert, delta=delta, seed=seed, env_options=env,
                              device=resolve_device(device))
    write_csv(out_csv, frame)
    print(frame.to_string(index=False))


def certify_summary_job(inputs: Sequence[str], out_csv, *, n_cert: Sequence[int] | None = None) -> None:
    write_csv(out_csv, pd.concat([read_certificate(p, n_cert) for p in inputs], ignore_index=True))


def known_answer_job(members: Sequence[str], quantiles: Sequence[str], cells: Sequence[str], nominal_cell, out_stem,
                     figure_stem, *, seeds, alpha, n_cal, horizon, trials, evaluation_seed, env, device) -> None:
    """The members against their system's known answer (``hjcp.known_answer``): csv and md at ``out_stem``,
    and the safe sets' figure (``hjcp.figures.safe_sets``) at ``figure_stem``, from the same grid values;
    ``n_cal`` calibration states, their V* rolled out over ``horizon`` steps, stand behind each quantile."""
    from hjcp import figures
    from hjcp.config import resolve_device
    from hjcp.known_answer import grid_values, report, report_markdown, safe_set_slices
    from hjcp.member import load_member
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
    figures.save(figures.safe_sets(slices["p"], slices["v"], slices["truth"], slices["grid_value"], members_drawn,
                                   alpha), figure_stem)


# -- coverage audit ------------------------------------------------------------------------------

def _write_fresh(member, out_csv, *, seed: int, n_fresh: int, env: dict) -> None:
    """Fresh calibration-like states of one member (their own streams) and their scores: coverage kind (a)."""
    from hjcp.calibration import COVERAGE_STREAMS, calibrate_seeded
    from hjcp.systems import make_env

    table = calibrate_seeded(make_env(env), member, n_fresh, seed, streams=COVERAGE_STREAMS)
    write_csv(out_csv, table)
    print(f"member {seed}: {len(table)} fresh calibration-like states")


def joint_residuals_job(members: Sequence[str], out_csv, *, seeds, n_cal: int, n_fresh: int, env: dict,
                        device: str) -> None:
    """An ensemble's residuals ``V_j - V*_j`` at its own q = 0 switching states: ``n_cal`` for the joint
    calibration mode and ``n_fresh`` fresh ones for its coverage (a); one column ``r<seed>`` per member."""
    from hjcp.config import resolve_device
    from hjcp.ensemble_calibration import residuals
    from hjcp.member import load_member
    from hjcp.seeding import stream
    from hjcp.systems import make_env

    device = resolve_device(device)
    environment = make_env(env)
    loaded = [load_member(p, device) for p in members]
    frames = []
    for split, n, key in (("calibration", n_cal, "joint"), ("fresh", n_fresh, "coverage-joint")):
        r = residuals(environment, loaded, n, initial_generator=stream(f"{key}-calibration", 0, device=device),
                      pick_generator=stream(f"{key}-pick", 0, device=device)).double().cpu().numpy()
        frames.append(pd.DataFrame({"split": split, **{f"r{s}": r[:, j] for j, s in enumerate(seeds)}}))
    write_csv(out_csv, pd.concat(frames, ignore_index=True))


def _joint_residuals(path, seeds):
    frame = read_table(path, ["split", *(f"r{s}" for s in seeds)], "joint_residuals")
    columns = [f"r{s}" for s in seeds]
    parts = {split: frame.loc[frame.split == split, columns].to_numpy(dtype=float) for split in ("calibration", "fresh")}
    for split, values in parts.items():
        if values.shape[0] == 0 or not np.isfinite(values).all():
            raise artifact_error(path, f"its {split} rows are missing or not finite", "joint_residuals")
    return parts


def _joint_calibration_for(mode: str, joint_csv, seeds):
    """The JointCalibration that ``mode`` calibrates on, from a ``joint_residuals`` file; None if it needs none."""
    from hjcp.ensemble_calibration import joint_calibration
    from hjcp.ensemble_calibration import mode as calibration_mode

    if not calibration_mode(mode).needs_joint:
        return None
    return joint_calibration(_joint_residuals(joint_csv, seeds)["calibration"])


def coverage_audit_job(members: Sequence[str], calibrations: Sequence[str], fresh: Sequence[str], joint_csv,
                       deployed: Sequence[str], outs: Sequence[str], *, seeds, alphas: Sequence[float], strategies,
                       modes=None, n_cal=None, env: dict, device: str) -> None:
    """The coverage audit at each alpha of ``alphas`` (``hjcp.coverage.audit``), written to ``outs`` in that
    order: members, and the full ensemble in every mode. ``deployed`` holds the (b) states that the evaluate
    stage wrote, for each alpha in turn one file per controller of ``hjcp.coverage.audit_policies`` in its order.
    One ``SafeReturns`` serves every alpha, so each member's V* of a state is computed once."""
    from hjcp.config import resolve_device
    from hjcp.coverage import SafeReturns, audit, audit_policies, deployment_columns, deployment_from_frame
    from hjcp.ensemble_calibration import joint_calibration
    from hjcp.member import load_member
    from hjcp.systems import make_env

    device = resolve_device(device)
    environment = make_env(env)
    policies = audit_policies(seeds, strategies, modes)
    alphas, outs, deployed = [float(a) for a in alphas], list(outs), list(deployed)
    if len(outs) != len(alphas) or len(deployed) != len(policies) * len(alphas):
        raise ValueError(f"the audit at alphas {alphas} writes one file per alpha and reads {len(policies)} "
                         f"deployment-state files per alpha ({', '.join(policies)}); got {len(outs)} output and "
                         f"{len(deployed)} deployment-state files")
    loaded = {int(s): load_member(p, device) for s, p in zip(seeds, members)}
    scores = {int(s): read_scores(p, n_cal) for s, p in zip(seeds, calibrations)}
    fresh_scores = {int(s): read_scores(p, rule="calibrate") for s, p in zip(seeds, fresh)}
    parts = _joint_residuals(joint_csv, seeds)
    joint = joint_calibration(parts["calibration"])
    v_star = SafeReturns(environment)
    for i, (alpha, out_csv) in enumerate(zip(alphas, outs)):
        paths = dict(zip(policies, deployed[i * len(policies):(i + 1) * len(policies)]))

        def states_of(name, paths=paths):
            frame = read_table(paths[name], deployment_columns(environment.state_dim), "evaluate")
            try:
                return deployment_from_frame(frame, environment.state_dim, device)
            except ValueError as exc:  # a value that is not a number
                raise artifact_error(paths[name], str(exc), "evaluate") from exc

        rows = audit(environment, loaded, scores, fresh_scores, alpha, states_of, joint=joint,
                     fresh_residuals=parts["fresh"], strategies=strategies, modes=modes, v_star=v_star)
        write_csv(out_csv, pd.DataFrame(rows))
        print(f"alpha {alpha:g}:")
        print(pd.DataFrame(rows).round(4).to_string(index=False))
    print(f"V* of {v_star.computed} states for {v_star.asked} (b) states")


def coverage_summary_job(inputs: Sequence[str], out_stem, *, alpha: float) -> None:
    from hjcp.coverage import AUDIT_COLUMNS, audit_markdown

    table = pd.concat([read_table(p, AUDIT_COLUMNS, "coverage_audit") for p in inputs], ignore_index=True)
    table = table.sort_values(["alpha", "kind", "policy", "mode"], kind="stable", ignore_index=True)
    markdown = audit_markdown(table, alpha)
    write_csv_markdown(out_stem, table, markdown)
    print(markdown)


def validity_figure_job(summary_csv, out_stem) -> None:
    from hjcp import figures
    from hjcp.coverage import AUDIT_COLUMNS

    figures.save(figures.coverage_validity(read_table(summary_csv, AUDIT_COLUMNS, "coverage_summary")), out_stem)


# -- risk-controlled alpha -----------------------------------------------------------------------

def risk_job(controller: str, members: Sequence[str], quantiles: Sequence[str], cells: Sequence[str], out_csv,
             *, alphas, epsilon, delta, n_cert, trials=None, env: dict, device: str) -> None:
    """Learn then Test for one policy on its evaluation cells (``cells``, one per alpha of ``alphas``), then
    Phase 2 at the chosen alpha on a fresh stream (``hjcp.risk.risk_from_curve``). ``quantiles`` lists each
    alpha's quantile files in turn, as the evaluate job takes them."""
    from hjcp.config import resolve_device
    from hjcp.evaluation import load_controller, parse_controller, summarize
    from hjcp.risk import risk_from_curve
    from hjcp.seeding import stream
    from hjcp.systems import make_env

    spec = parse_controller(controller)
    alphas = [float(a) for a in alphas]
    if len(cells) != len(alphas):
        raise ValueError(f"{controller}: {len(alphas)} alphas but {len(cells)} evaluation cells")
    curve = summarize(read_cells(cells, trials))
    if curve.controller.nunique() != 1 or curve.controller.iloc[0] != spec.name:
        raise ValueError(f"{controller}: its risk control read cells of {sorted(set(curve.controller))}")
    if sorted(curve.alpha) != sorted(alphas):
        raise ValueError(f"{controller}: the cells hold alphas {sorted(curve.alpha)}, expected {sorted(alphas)}")
    sources = _quantile_sources(controller, quantiles, alphas)
    device = resolve_device(device)
    environment = make_env(env)

    def make(alpha):  # called once, at the chosen alpha
        _, ctrl = load_controller(spec, _seeded(controller, members), sources[alpha], env, device, alpha)
        return ctrl, ctrl.quantiles[0] if spec.kind == "member" else float("nan")

    fresh = environment.sample_initial(int(n_cert), generator=stream("risk-certification", 0, device=device))
    row = {"policy": spec.name, "kind": spec.kind, "mode": spec.mode,
           **risk_from_curve(environment, make, curve, fresh, epsilon, delta)}
    write_csv(out_csv, pd.DataFrame([row]))
    print(row)


def risk_jobs(plan: dict, outs: Sequence[str], *, inputs: Sequence[str] | None = None, **options) -> None:
    """``risk_job`` for each policy of ``plan`` (policy -> its ``members``, ``quantiles`` and ``cells``), written
    to ``outs`` in the plan's order. With ``inputs``, the files the job declares: each planned file must be one,
    so that no file is read that the workflow does not track."""
    outs = list(outs)
    if len(outs) != len(plan):
        raise ValueError(f"risk control plans {len(plan)} policies ({', '.join(plan)}) but writes {len(outs)} files")
    if inputs is not None:
        declared = {str(p) for p in inputs}
        undeclared = sorted({str(p) for entry in plan.values() for paths in entry.values() for p in paths} - declared)
        if undeclared:
            raise ValueError(f"risk control reads files that are not among its inputs: {undeclared}")
    for (policy, entry), out_csv in zip(plan.items(), outs):
        risk_job(policy, entry["members"], entry["quantiles"], entry["cells"], out_csv, **options)


RISK_COLUMNS = ("policy", "kind", "mode", "epsilon", "delta", "alpha", "selection_violation", "fresh_violation",
                "fresh_success", "certified_safe")


def risk_table_job(inputs: Sequence[str], out_stem) -> None:
    from hjcp.tables import risk_markdown

    table = pd.concat([read_table(p, RISK_COLUMNS, "risk") for p in inputs], ignore_index=True)
    markdown = risk_markdown(table)
    write_csv_markdown(out_stem, table, markdown)
    print(markdown)


# -- every subset ----------------------------------------------------------------------------------

def subset_cells_job(members: Sequence[str], calibrations: Sequence[str], out_csv, *, seeds, size: int, last: int,
                     alpha: float, trials: int, evaluation_seed: int, strategies, n_joint: int, modes=None,
                     n_cal=None, env: dict, device: str) -> None:
    """Algorithm 2 for every subset of ``size`` of the members ``seeds`` whose highest seed is ``last``
    (``hjcp.subsets.subsets_of_job``), in every mode and strategy, on the evaluation trials."""
    from hjcp.config import resolve_device
    from hjcp.ensemble_calibration import MODES
    from hjcp.evaluation import initial_states
    from hjcp.member import load_member
    from hjcp.subsets import evaluate_subsets, subsets_of_job
    from hjcp.systems import make_env

    device = resolve_device(device)
    environment = make_env(env)
    loaded = {int(s): load_member(p, device) for s, p in zip(seeds, members)}
    scores = {int(s): read_scores(p, n_cal) for s, p in zip(seeds, calibrations)}
    chosen = subsets_of_job(seeds, size, last)
    x0 = initial_states(environment, trials, "evaluation", evaluation_seed, device=device)
    table = evaluate_subsets(environment, loaded, scores, chosen, alpha, x0, strategies=strategies,
                             modes=list(modes or MODES), n_joint=n_joint)
    write_csv(out_csv, table)
    print(table.round(4).to_string(index=False))


SUBSET_COLUMNS = ("subset", "size", "mode", "strategy", "alpha", "trials", "violation", "violation_low",
                  "violation_high", "success", "success_low", "success_high")


def subsets_table_job(inputs: Sequence[str], member_cells: Sequence[str], selection_cells: Sequence[str], out_stem,
                      figure_stem, *, max_violation: float, trials=None) -> None:
    """All subsets against their members (csv, md) and the figure."""
    from hjcp import figures
    from hjcp.evaluation import parse_subset
    from hjcp.subsets import compare, summary_markdown

    ensembles = pd.concat([read_table(p, SUBSET_COLUMNS, "subset_cells") for p in inputs], ignore_index=True)
    # The jobs split the subsets by size and highest seed; the table lists them by size, then in order.
    def by_size_then_seeds(label):
        seeds = parse_subset(label)
        return len(seeds), seeds

    ensembles = ensembles.sort_values("subset", key=lambda labels: labels.map(by_size_then_seeds), kind="stable",
                                      ignore_index=True)
    table = compare(ensembles, read_cells(member_cells, trials), read_cells(selection_cells, trials), max_violation)
    markdown = summary_markdown(table)
    write_csv_markdown(out_stem, table, markdown)
    figures.save(figures.subsets(table), figure_stem)
    print(markdown)


# -- paper outputs ---------------------------------------------------------------------------------

def table1_job(cells: Sequence[str], quantiles: Sequence[str], out_stem, *, seeds, alpha, configurations,
               trials=None, paper=True) -> None:
    from hjcp.tables import table1, table1_latex, table1_markdown, write_table

    qs = {int(s): read_quantile(p, alpha) for s, p in zip(seeds, quantiles)}
    t = table1(read_cells(cells, trials), qs, seeds, alpha, paper=paper, configurations=configurations)
    write_table(out_stem, t, table1_markdown(t), table1_latex(t))
    print(table1_markdown(t))


def table2_job(cells: Sequence[str], selection: Sequence[str], out_stem, *, subsets, alpha, max_violation,
               configurations, trials=None, paper=True) -> None:
    from hjcp.evaluation import parse_subset
    from hjcp.tables import table2, table2_latex, table2_markdown, write_table

    t = table2(read_cells(cells, trials), read_cells(selection, trials), [parse_subset(s) for s in subsets], alpha,
               max_violation, paper=paper, configurations=configurations)
    write_table(out_stem, t, table2_markdown(t), table2_latex(t))
    print(table2_markdown(t))


def robustness_figure_job(cells: Sequence[str], out_stem, *, controllers, titles, trials=None) -> None:
    from hjcp import figures
    from hjcp.evaluation import summarize

    figures.save(figures.robustness(summarize(read_cells(cells, trials)), controllers, titles), out_stem)


def alpha_curves_figure_job(cells: Sequence[str], out_stem, *, controllers, titles, max_violation,
                            trials=None) -> None:
    from hjcp import figures
    from hjcp.evaluation import summarize

    figures.save(figures.alpha_curves(summarize(read_cells(cells, trials)), controllers, titles, max_violation),
                 out_stem)


def strategies_figure_job(cells: Sequence[str], out_stem, *, controllers, trials=None) -> None:
    """Fig. 3a over ``controllers``: a configuration's label -> the full ensemble's controller in it."""
    from hjcp import figures
    from hjcp.evaluation import summarize

    figures.save(figures.strategies(summarize(read_cells(cells, trials)), controllers), out_stem)


def certificate_figure_job(cert_csv, out_stem, *, policy, n_cert=None) -> None:
    from hjcp import figures

    figures.save(figures.certificate(read_certificate(cert_csv, n_cert), policy), out_stem)


def environment_figure_job(members: Sequence[str], quantiles: Sequence[str], out_stem, *, seeds, alpha,
                           strategy, env, figure_seed, device) -> None:
    """Fig. 4 on the first sampled initial state where pi_nom fails (the case a filter is for)."""
    from hjcp import figures
    from hjcp.config import resolve_device
    from hjcp.evaluation import subset_label
    from hjcp.filters import EnsembleFilter
    from hjcp.member import load_member
    from hjcp.nominal import NominalController
    from hjcp.seeding import stream
    from hjcp.systems import make_env

    device = resolve_device(device)
    environment = make_env(env)
    loaded = [load_member(p, device) for p in members]
    filt = EnsembleFilter(loaded, [read_quantile(p, alpha) for p in quantiles], strategy, env=environment)
    candidates = environment.sample_initial(256, generator=stream("figure", figure_seed, device=device))
    x0, runs = figures.scene_runs(environment, {r"$\pi^{nom}$ only": NominalController(environment),
                                                f"ensemble {subset_label(seeds)} ({strategy}), α={alpha:g}": filt},
                                  candidates)
    figures.save(figures.environment(x0, runs, environment.road, environment.goal_y), out_stem)


def member_figures_job(member_path, history_csv, calibration_csv, quantiles_json, training_stem, scores_stem,
                       *, seed) -> None:
    from hjcp import figures
    from hjcp.member import read_checkpoint

    selected = int(read_checkpoint(member_path)["selected_update"])
    history = read_table(history_csv, ("update", "critic_loss", "val_violation"), "train")
    figures.save(figures.training_curves(history, selected, seed), training_stem)
    record = json.loads(Path(quantiles_json).read_text())
    qs = {a: float(v["q_hat"]) for a, v in record["quantiles"].items()}
    scores = read_scores(calibration_csv)
    figures.save(figures.score_histogram(scores, qs, seed), scores_stem)


def stem(path: str) -> str:
    """``results/tables/table1.csv`` -> ``results/tables/table1``: the files of one output share a stem."""
    return str(Path(path).with_suffix(""))
