"""The jobs that write the paper's tables, our tables and every figure, from the files the stages wrote."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from hjcp.artifacts import (read_cells, read_certificate, read_quantile, read_scores, read_table, write_csv,
                            write_csv_markdown)


# -- our tables -------------------------------------------------------------------------------

def _cells_by_controller(paths: Sequence[str], trials=None) -> dict[str, pd.DataFrame]:
    frame = read_cells(paths, trials)
    return {name: cells.reset_index(drop=True) for name, cells in frame.groupby("controller", sort=False)}


def primary_plan_job(cells: Sequence[str], selection: Sequence[str], out_json, *, configurations, ensembles,
                     settings: dict, max_violation: float, trials=None) -> None:
    """The primary family's plan (``hjcp.evaluate.primary.primary_plan``) from the evaluate stage's cells of the
    full ensemble in each of ``configurations`` (named ``ensembles``, in that order) and of every member, and
    the members' selection cells."""
    from hjcp.artifacts import write_json
    from hjcp.evaluate.primary import primary_plan

    found = _cells_by_controller(cells, trials)
    members = {c: f for c, f in found.items() if c.startswith("member")}
    plan = primary_plan({k: found[e] for k, e in zip(configurations, ensembles)}, members,
                        _cells_by_controller(selection, trials), margins=settings["margins"],
                        level=settings["level"], power=settings["power"], step=settings["step"],
                        max_trials=settings["max_trials"], max_violation=max_violation)
    plan["seed"] = int(settings["seed"])
    plan["ensembles"] = dict(zip(configurations, ensembles))
    write_json(out_json, plan)
    print(json.dumps(plan, indent=1))


def primary_table_job(cells: Sequence[str], plan_json, out_stem) -> None:
    """The primary family's table on its own stream (``hjcp.evaluate.primary.primary_table``)."""
    from hjcp.evaluate.primary import primary_markdown, primary_table

    plan = json.loads(Path(plan_json).read_text())
    found = _cells_by_controller(cells, plan["trials"])
    table = primary_table(plan, {k: found[e] for k, e in plan["ensembles"].items()}, found[plan["best_member"]])
    markdown = primary_markdown(table, plan)
    write_csv_markdown(out_stem, table, markdown)
    print(markdown)


def coverage_summary_job(inputs: Sequence[str], out_stem, *, alpha: float) -> None:
    from hjcp.evaluate.coverage import AUDIT_COLUMNS, audit_markdown, coverage_tests

    table = pd.concat([read_table(p, AUDIT_COLUMNS, "coverage_audit") for p in inputs], ignore_index=True)
    table = table.sort_values(["alpha", "kind", "policy", "mode"], kind="stable", ignore_index=True)
    table = coverage_tests(table)
    markdown = audit_markdown(table, alpha)
    write_csv_markdown(out_stem, table, markdown)
    print(markdown)


def deployment_table_job(cells: Sequence[str], coverage_csvs: Sequence[str], out_stem, *, alpha: float,
                         margins: dict, trials=None) -> None:
    """Every member and the full ensemble in every mode at one alpha (``hjcp.report.deployment``), with the
    coverage summaries of the audits that cover them (``latest_audits``)."""
    from hjcp.evaluate.coverage import AUDIT_COLUMNS, TEST_COLUMNS
    from hjcp.report.deployment import deployment_markdown, deployment_table, latest_audits

    coverage = latest_audits([read_table(p, (*AUDIT_COLUMNS, *TEST_COLUMNS), "coverage_summary")
                              for p in coverage_csvs])
    table = deployment_table(read_cells(cells, trials), coverage, alpha, margins)
    markdown = deployment_markdown(table, margins)
    write_csv_markdown(out_stem, table, markdown)
    print(markdown)


RISK_COLUMNS = ("policy", "kind", "mode", "epsilon", "delta", "alpha", "selection_violation", "fresh_violation",
                "fresh_success", "certified_safe")


def risk_table_job(inputs: Sequence[str], out_stem) -> None:
    from hjcp.report.tables import risk_markdown

    table = pd.concat([read_table(p, RISK_COLUMNS, "risk") for p in inputs], ignore_index=True)
    markdown = risk_markdown(table)
    write_csv_markdown(out_stem, table, markdown)
    print(markdown)


SUBSET_COLUMNS = ("subset", "size", "mode", "strategy", "alpha", "trials", "violation", "violation_low",
                  "violation_high", "success", "success_low", "success_high", "violated_trials", "success_trials")


def subsets_table_job(inputs: Sequence[str], member_cells: Sequence[str], selection_cells: Sequence[str], out_stem,
                      figure_stem, *, max_violation: float, margins=None, trials=None) -> None:
    """All subsets against their members (csv, md) and the figure."""
    from hjcp.evaluate.names import parse_subset
    from hjcp.evaluate.subsets import compare, summary_markdown
    from hjcp.report.figures.audits import subsets
    from hjcp.report.figures.base import save

    ensembles = pd.concat([read_table(p, SUBSET_COLUMNS, "subset_cells", dtype={"violated_trials": str,
                                                                                "success_trials": str})
                           for p in inputs], ignore_index=True)
    # The jobs split the subsets by size and highest seed; the table lists them by size, then in order.
    def by_size_then_seeds(label):
        seeds = parse_subset(label)
        return len(seeds), seeds

    ensembles = ensembles.sort_values("subset", key=lambda labels: labels.map(by_size_then_seeds), kind="stable",
                                      ignore_index=True)
    table = compare(ensembles, read_cells(member_cells, trials), read_cells(selection_cells, trials), max_violation,
                    margins)
    markdown = summary_markdown(table)
    write_csv_markdown(out_stem, table, markdown)
    save(subsets(table), figure_stem)
    print(markdown)


def draws_table_job(inputs: Sequence[str], member_cells: Sequence[str], selection_cells: Sequence[str], draws_csv,
                    out_stem, figure_stem, *, pool, max_violation: float, margins: dict, seed: int,
                    trials=None) -> None:
    """Every draw against its best member (``draws_csv``), the summary over draws (csv, md) and its figure."""
    from hjcp.evaluate.draws import across_draws, draws_markdown, trial_differences
    from hjcp.evaluate.subsets import MARGINS, compare
    from hjcp.report.figures.audits import draws
    from hjcp.report.figures.base import save

    margins = {**MARGINS, **(margins or {})}
    ensembles = pd.concat([read_table(p, SUBSET_COLUMNS, "draw_cells", dtype={"violated_trials": str,
                                                                             "success_trials": str})
                           for p in inputs], ignore_index=True)
    members = read_cells(member_cells, trials)
    table = compare(ensembles, members, read_cells(selection_cells, trials), max_violation, margins)
    write_csv(draws_csv, table)
    summary = across_draws(table, trial_differences(ensembles, table, members), margins, seed)
    markdown = draws_markdown(summary, table, margins, pool)
    write_csv_markdown(out_stem, summary, markdown)
    save(draws(table, margins), figure_stem)
    print(markdown)


def adaptive_table_job(inputs: Sequence[str], out_stem, figure_stem, *, alpha: float, step: float, batch: int,
                       margins: dict, trials: int | None = None) -> None:
    """The adaptive table (``hjcp.report.adaptive``, csv and md) and its figure from every distribution's
    sequences (``hjcp.evaluate.adaptive.COLUMNS``), each checked to hold ``trials`` trials per controller and
    mode."""
    from hjcp.artifacts import artifact_error
    from hjcp.evaluate.adaptive import COLUMNS
    from hjcp.evaluate.subsets import MARGINS
    from hjcp.report.adaptive import adaptive_markdown, adaptive_table
    from hjcp.report.figures.audits import adaptive
    from hjcp.report.figures.base import save

    frames = []
    for path in inputs:
        frame = read_table(path, COLUMNS, "adaptive_run")
        sizes = frame.groupby(["controller", "mode"]).size()
        if trials is not None and not (sizes == int(trials)).all():
            raise artifact_error(path, f"holds {sorted(set(sizes))} trials per controller and mode, not {trials}",
                                 "adaptive_run")
        frames.append(frame)
    sequences = pd.concat(frames, ignore_index=True)
    table = adaptive_table(sequences, {**MARGINS, **(margins or {})})
    markdown = adaptive_markdown(table, alpha, step, batch)
    write_csv_markdown(out_stem, table, markdown)
    save(adaptive(sequences, alpha), figure_stem)
    print(markdown)


# -- the paper's tables, and the figures ---------------------------------------------------------

def table1_job(cells: Sequence[str], quantiles: Sequence[str], out_stem, *, seeds, alpha, configurations,
               trials=None, paper=True, mode_quantiles: Sequence[str] = ()) -> None:
    """Table 1 (``hjcp.report.tables.table1``): ``quantiles`` are the members' files in the paper's mode, in the
    order of ``seeds``, and ``mode_quantiles`` the members' files in the other modes that calibrate one member,
    whose and in which mode each is read from its name."""
    from hjcp.artifacts import read_ensemble_quantiles
    from hjcp.core.layout import parse_path
    from hjcp.evaluate.names import parse_controller
    from hjcp.report.tables import table1, table1_latex, table1_markdown, write_table

    qs = {int(s): read_quantile(p, alpha) for s, p in zip(seeds, quantiles)}
    modes: dict[str, dict[int, float]] = {}
    for path in mode_quantiles:
        spec = parse_controller(parse_path(path).fields["owner"])  # member3_closed_loop_tested: a member's name
        modes.setdefault(spec.mode, {}).update(read_ensemble_quantiles(path, alpha, spec.members, spec.mode))
    t = table1(read_cells(cells, trials), qs, seeds, alpha, paper=paper, configurations=configurations,
               member_modes=modes)
    write_table(out_stem, t, table1_markdown(t), table1_latex(t))
    print(table1_markdown(t))


def table2_job(cells: Sequence[str], selection: Sequence[str], out_stem, *, subsets, alpha, max_violation,
               configurations, trials=None, paper=True) -> None:
    from hjcp.evaluate.names import parse_subset
    from hjcp.report.tables import table2, table2_latex, table2_markdown, write_table

    t = table2(read_cells(cells, trials), read_cells(selection, trials), [parse_subset(s) for s in subsets], alpha,
               max_violation, paper=paper, configurations=configurations)
    write_table(out_stem, t, table2_markdown(t), table2_latex(t))
    print(table2_markdown(t))


def cell_figure_job(cells: Sequence[str], out_stem, *, figure: str, args: dict, trials=None) -> None:
    """A figure drawn from evaluation cells (``hjcp.report.figures.cell_figures``): its drawing function on the
    summary of ``cells``, with ``args``."""
    from hjcp.evaluate.cells import summarize
    from hjcp.report.figures import cell_figures, cells as drawings, figure as registered
    from hjcp.report.figures.base import save

    if figure not in cell_figures():
        raise ValueError(f"{figure!r} is not a figure drawn from evaluation cells; those are {cell_figures()}")
    draw = getattr(drawings, registered(figure).draw.removeprefix("cells."))
    save(draw(summarize(read_cells(cells, trials)), **args), out_stem)


def certificate_figure_job(cert_csv, out_stem, *, policy, n_cert=None) -> None:
    from hjcp.report.figures.audits import certificate
    from hjcp.report.figures.base import save

    save(certificate(read_certificate(cert_csv, n_cert), policy), out_stem)


def environment_figure_job(members: Sequence[str], quantiles: Sequence[str], out_stem, *, seeds, alpha,
                           strategy, env, figure_seed, device) -> None:
    """Fig. 4 on the first sampled initial state where pi_nom fails (the case a filter is for)."""
    from hjcp.core.device import resolve_device
    from hjcp.evaluate.names import subset_label
    from hjcp.evaluate.scene import scene_runs
    from hjcp.report.figures.base import save
    from hjcp.report.figures.scene import environment
    from hjcp.safety.filters import EnsembleFilter
    from hjcp.learn.member import load_member
    from hjcp.core.nominal import NominalController
    from hjcp.core.seeding import stream
    from hjcp.systems import make_env

    device = resolve_device(device)
    system = make_env(env)
    loaded = [load_member(p, device) for p in members]
    filt = EnsembleFilter(loaded, [read_quantile(p, alpha) for p in quantiles], strategy, env=system)
    candidates = system.sample_initial(256, generator=stream("figure", figure_seed, device=device))
    x0, runs = scene_runs(system, {r"$\pi^{nom}$ only": NominalController(system),
                                   f"ensemble {subset_label(seeds)} ({strategy}), α={alpha:g}": filt}, candidates)
    save(environment(x0, runs, system.road, system.goal_y), out_stem)


def value_slice_job(members: Sequence[str], quantiles: Sequence[str], out_stem, *, seeds, alpha, env,
                    figure_seed, device, horizon=None, grid=(41, 81)) -> None:
    """The learned values over the ego's position in Fig. 4's scene (the first sampled initial state where pi_nom
    fails), for each member at ``alpha``: V, V - q_hat and the rollout V*."""
    import numpy as np

    from hjcp.core.device import resolve_device
    from hjcp.core.nominal import NominalController
    from hjcp.core.rollout import first_failing
    from hjcp.core.seeding import stream
    from hjcp.evaluate.value_slice import value_slice
    from hjcp.learn.member import load_member
    from hjcp.report.figures.base import save
    from hjcp.report.figures.scene import value_slice as draw_value_slice
    from hjcp.systems import make_env

    device = resolve_device(device)
    environment = make_env(env)
    loaded = {int(s): load_member(p, device) for s, p in zip(seeds, members)}
    q_hat = {int(s): read_quantile(p, alpha) for s, p in zip(seeds, quantiles)}
    candidates = environment.sample_initial(256, generator=stream("figure", figure_seed, device=device))
    scene = first_failing(environment, NominalController(environment), candidates)[0]
    road = environment.road
    data = value_slice(environment, loaded, q_hat, scene, x_values=np.linspace(road[0], road[1], grid[0]),
                       y_values=np.linspace(0.0, 16.0, grid[1]), horizon=horizon)
    save(draw_value_slice(data, road, environment.goal_y), out_stem)
    for i, s in enumerate(data.seeds):
        released = (data.released[i] > 0) & (data.margin > 0)
        unsafe_release = released & (data.rollout[i] <= 0)
        print(f"member {s}: V - q_hat > 0 on {released.mean():.3f} of the grid; V* <= 0 on "
              f"{unsafe_release.sum()} of those {released.sum()} states")


def member_figures_job(member_path, history_csv, calibration_csv, quantiles_json, training_stem, scores_stem,
                       *, seed) -> None:
    from hjcp.learn.member import read_checkpoint
    from hjcp.report.figures.base import save
    from hjcp.report.figures.members import score_histogram, training_curves

    checkpoint = read_checkpoint(member_path)
    history = read_table(history_csv, ("update", "critic_loss", "val_violation"), "train")
    save(training_curves(history, int(checkpoint["selected_update"]), seed, checkpoint.get("training_stop")),
         training_stem)
    record = json.loads(Path(quantiles_json).read_text())
    qs = {a: float(v["q_hat"]) for a, v in record["quantiles"].items()}
    scores = read_scores(calibration_csv)
    save(score_histogram(scores, qs, seed), scores_stem)


def validity_figure_job(summary_csv, out_stem) -> None:
    from hjcp.evaluate.coverage import AUDIT_COLUMNS
    from hjcp.report.figures.audits import coverage_validity
    from hjcp.report.figures.base import save

    save(coverage_validity(read_table(summary_csv, AUDIT_COLUMNS, "coverage_summary")), out_stem)
