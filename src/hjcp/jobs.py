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

from hjcp.io import read_cells, read_certificate, read_quantile, read_scores, read_table, write_csv, write_json


TORCH_RULES = {"train", "calibrate", "evaluate", "evaluate_nominal", "evaluate_selection", "certify", "fig4_env"}


@contextlib.contextmanager
def job(snakemake):
    """Send the job's output to its log and pin torch to the rule's threads."""
    log_path = Path(snakemake.log[0])
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        if snakemake.rule in TORCH_RULES:
            import torch

            torch.set_num_threads(int(snakemake.threads))
            torch.set_flush_denormal(True)
        try:
            yield
        except BaseException:
            traceback.print_exc()
            raise


def calibrate_job(member_path, out_csv, *, seed: int, n_cal: int, horizon: int, env: dict, device: str) -> None:
    from hjcp.calibration import calibrate_seeded
    from hjcp.config import resolve_device
    from hjcp.env import Highway
    from hjcp.member import load_member

    member = load_member(member_path, resolve_device(device))
    table = calibrate_seeded(Highway(**env), member, n_cal, seed, horizon=horizon)
    write_csv(out_csv, table)
    print(f"member {seed}: {len(table)} calibration states, mean score {table.score.mean():.4f}")


def quantile_job(calibration_csv, out_json, *, seed: int, alpha: float, n_cal: int | None = None) -> None:
    from hjcp.conformal import quantile_record

    scores = read_scores(calibration_csv, n_cal)
    record = quantile_record(scores, alpha, seed)
    write_json(out_json, record)
    print(json.dumps(record))


def quantiles_job(inputs: Sequence[str], out_json, *, seed: int) -> None:
    """Gather one member's per-alpha quantiles, adding Lemma 1's Beta law of the conditional coverage."""
    from hjcp.conformal import coverage_distribution
    from hjcp.evaluation import alpha_label

    quantiles = {}
    for path in inputs:
        read_quantile(path)  # checks q_hat before it is gathered
        record = json.loads(Path(path).read_text())
        entry = {"q_hat": record["q_hat"], "rank": record["rank"]}
        try:
            law = coverage_distribution(record["n_cal"], record["alpha"])
            entry["coverage_beta"] = [int(law.args[0]), int(law.args[1])]
            entry["coverage_mean"] = float(law.mean())
        except ValueError:
            entry["coverage_beta"] = None
            entry["coverage_mean"] = 1.0
        quantiles[alpha_label(record["alpha"])] = entry
        n_cal = record["n_cal"]
    write_json(out_json, {"seed": int(seed), "n_cal": n_cal, "quantiles": quantiles})


def _seeded(controller: str, paths: Sequence[str]) -> dict[int, str]:
    from hjcp.evaluation import parse_controller

    seeds = parse_controller(controller).members
    if len(seeds) != len(paths):
        raise ValueError(f"{controller}: {len(seeds)} members but {len(paths)} files")
    return dict(zip(seeds, paths))


def evaluate_job(controller, members, quantiles, out_csv, *, alpha, trials, seed, env, device,
                 stream_name="evaluation") -> None:
    from hjcp.config import resolve_device
    from hjcp.evaluation import run_cell

    frame = run_cell(controller, _seeded(controller, members), _seeded(controller, quantiles),
                     trials=trials, seed=seed, alpha=alpha, env_options=env, device=resolve_device(device),
                     stream_name=stream_name)
    write_csv(out_csv, frame)
    print(f"{controller} alpha={alpha}: {int(frame.violated.sum())} violations, {int(frame.success.sum())} "
          f"successes, {int(frame.timed_out.sum())} timeouts in {len(frame)} trials")


def summary_job(cells: Sequence[str], out_csv, *, trials: int | None = None) -> None:
    from hjcp.evaluation import summarize

    write_csv(out_csv, summarize(read_cells(cells, trials)))


def certify_job(controller, members, quantiles, out_csv, *, alpha, n_cert, delta, seed, env, device) -> None:
    from hjcp.config import resolve_device
    from hjcp.evaluation import run_certification

    frame = run_certification(controller, _seeded(controller, members), _seeded(controller, quantiles),
                              alpha=alpha, n_cert=n_cert, delta=delta, seed=seed, env_options=env,
                              device=resolve_device(device))
    write_csv(out_csv, frame)
    print(frame.to_string(index=False))


def certify_summary_job(inputs: Sequence[str], out_csv, *, n_cert: Sequence[int] | None = None) -> None:
    write_csv(out_csv, pd.concat([read_certificate(p, n_cert) for p in inputs], ignore_index=True))


# -- paper outputs ---------------------------------------------------------------------------------

def table1_job(cells: Sequence[str], quantiles: Sequence[str], out_stem, *, seeds, alpha, trials=None) -> None:
    from hjcp.tables import table1, table1_latex, table1_markdown, write_table

    qs = {int(s): read_quantile(p, alpha) for s, p in zip(seeds, quantiles)}
    t = table1(read_cells(cells, trials), qs, seeds, alpha)
    write_table(out_stem, t, table1_markdown(t), table1_latex(t))
    print(table1_markdown(t))


def table2_job(cells: Sequence[str], selection: Sequence[str], out_stem, *, subsets, alpha, max_violation,
               trials=None) -> None:
    from hjcp.evaluation import parse_subset
    from hjcp.tables import table2, table2_latex, table2_markdown, write_table

    t = table2(read_cells(cells, trials), read_cells(selection, trials), [parse_subset(s) for s in subsets], alpha,
               max_violation)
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


def strategies_figure_job(cells: Sequence[str], out_stem, *, multiple, single, trials=None) -> None:
    from hjcp import figures
    from hjcp.evaluation import summarize

    figures.save(figures.strategies(summarize(read_cells(cells, trials)), multiple, single), out_stem)


def certificate_figure_job(cert_csv, out_stem, *, policy, n_cert=None) -> None:
    from hjcp import figures

    figures.save(figures.certificate(read_certificate(cert_csv, n_cert), policy), out_stem)


def environment_figure_job(members: Sequence[str], quantiles: Sequence[str], out_stem, *, seeds, alpha,
                           strategy, env, figure_seed, device) -> None:
    """Fig. 4 on the first sampled initial state where pi_nom fails (the case a filter is for)."""
    from hjcp import figures
    from hjcp.config import resolve_device
    from hjcp.env import Highway
    from hjcp.evaluation import subset_label
    from hjcp.filters import EnsembleFilter
    from hjcp.member import load_member
    from hjcp.nominal import NominalController
    from hjcp.rollout import simulate
    from hjcp.seeding import stream

    device = resolve_device(device)
    environment = Highway(**(env or {}))
    loaded = [load_member(p, device) for p in members]
    filt = EnsembleFilter(loaded, [read_quantile(p, alpha) for p in quantiles], strategy, env=environment)
    candidates = environment.sample_initial(256, generator=stream("figure", figure_seed, device=device))
    nominal = simulate(environment, NominalController(), candidates)
    failing = nominal.violated.nonzero().squeeze(1)
    x0 = candidates[failing[:1]] if failing.numel() else candidates[:1]
    runs = {}
    for title, ctrl in ((r"$\pi^{nom}$ only", NominalController()),
                        (f"ensemble {subset_label(seeds)} ({strategy}), α={alpha:g}", filt)):
        out = simulate(environment, ctrl, x0, record=True)
        verdict = "violation" if out.violated.item() else "success" if out.success.item() else "timed out"
        runs[f"{title}\n{verdict} after {out.steps.item()} steps"] = (
            out.states[:, 0].cpu().numpy(), out.sources[:, 0].cpu().numpy(), int(out.steps.item()))
    figures.save(figures.environment(x0[0].cpu().numpy(), runs, environment.road), out_stem)


def member_figures_job(member_path, history_csv, calibration_csv, quantiles_json, training_stem, scores_stem,
                       *, seed) -> None:
    from hjcp import figures
    from hjcp.member import read_checkpoint

    selected = int(read_checkpoint(member_path)["selected_update"])
    history = read_table(history_csv, ("update", "critic_loss", "val_success"), "train")
    figures.save(figures.training_curves(history, selected, seed), training_stem)
    record = json.loads(Path(quantiles_json).read_text())
    qs = {a: float(v["q_hat"]) for a, v in record["quantiles"].items()}
    scores = read_scores(calibration_csv)
    figures.save(figures.score_histogram(scores, qs, seed), scores_stem)


def stem(path: str) -> str:
    """``results/tables/table1.csv`` -> ``results/tables/table1``: the files of one output share a stem."""
    return str(Path(path).with_suffix(""))
