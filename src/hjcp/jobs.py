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

from hjcp.io import read_quantile, write_csv, write_json


TORCH_RULES = {"train", "calibrate", "evaluate", "evaluate_nominal", "certify", "fig4_env"}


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


def quantile_job(calibration_csv, out_json, *, seed: int, alpha: float) -> None:
    from hjcp.conformal import quantile_record

    scores = pd.read_csv(calibration_csv, usecols=["score"]).score.to_numpy()
    record = quantile_record(scores, alpha, seed)
    write_json(out_json, record)
    print(json.dumps(record))


def quantiles_job(inputs: Sequence[str], out_json, *, seed: int) -> None:
    """Gather one member's per-alpha quantiles, adding Lemma 1's Beta law of the conditional coverage."""
    from hjcp.conformal import coverage_distribution
    from hjcp.evaluation import alpha_label

    quantiles = {}
    for path in inputs:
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


def evaluate_job(controller, members, quantiles, out_csv, *, alpha, trials, seed, env, device) -> None:
    from hjcp.config import resolve_device
    from hjcp.evaluation import run_cell

    frame = run_cell(controller, _seeded(controller, members), _seeded(controller, quantiles),
                     trials=trials, seed=seed, alpha=alpha, env_options=env, device=resolve_device(device))
    write_csv(out_csv, frame)
    print(f"{controller} alpha={alpha}: {int(frame.violated.sum())} violations, {int(frame.success.sum())} "
          f"successes, {int(frame.timed_out.sum())} timeouts in {len(frame)} trials")


def _read_cells(paths: Sequence[str]) -> pd.DataFrame:
    return pd.concat([pd.read_csv(p, keep_default_na=False, na_values=[""]) for p in paths], ignore_index=True)


def summary_job(cells: Sequence[str], out_csv) -> None:
    from hjcp.evaluation import summarize

    write_csv(out_csv, summarize(_read_cells(cells)))


def certify_job(controller, members, quantiles, out_csv, *, alpha, n_cert, delta, seed, env, device) -> None:
    from hjcp.config import resolve_device
    from hjcp.evaluation import run_certification

    frame = run_certification(controller, _seeded(controller, members), _seeded(controller, quantiles),
                              alpha=alpha, n_cert=n_cert, delta=delta, seed=seed, env_options=env,
                              device=resolve_device(device))
    write_csv(out_csv, frame)
    print(frame.to_string(index=False))


def concat_job(inputs: Sequence[str], out_csv) -> None:
    write_csv(out_csv, pd.concat([pd.read_csv(p) for p in inputs], ignore_index=True))


# -- paper outputs ---------------------------------------------------------------------------------

def table1_job(cells: Sequence[str], quantiles: Sequence[str], out_stem, *, seeds, alpha) -> None:
    from hjcp.tables import table1, table1_latex, table1_markdown, write_table

    qs = {int(s): read_quantile(p) for s, p in zip(seeds, quantiles)}
    t = table1(_read_cells(cells), qs, seeds, alpha)
    write_table(out_stem, t, table1_markdown(t), table1_latex(t))
    print(table1_markdown(t))


def table2_job(cells: Sequence[str], out_stem, *, subsets, alpha) -> None:
    from hjcp.evaluation import parse_subset
    from hjcp.tables import table2, table2_latex, table2_markdown, write_table

    t = table2(_read_cells(cells), [parse_subset(s) for s in subsets], alpha)
    write_table(out_stem, t, table2_markdown(t), table2_latex(t))
    print(table2_markdown(t))


def robustness_figure_job(cells: Sequence[str], out_stem, *, controllers, titles) -> None:
    from hjcp import figures
    from hjcp.evaluation import summarize

    figures.save(figures.robustness(summarize(_read_cells(cells)), controllers, titles), out_stem)


def strategies_figure_job(cells: Sequence[str], out_stem, *, multiple, single) -> None:
    from hjcp import figures
    from hjcp.evaluation import summarize

    figures.save(figures.strategies(summarize(_read_cells(cells)), multiple, single), out_stem)


def certificate_figure_job(cert_csv, out_stem, *, policy) -> None:
    from hjcp import figures

    figures.save(figures.certificate(pd.read_csv(cert_csv), policy), out_stem)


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
    filt = EnsembleFilter(loaded, [read_quantile(p) for p in quantiles], strategy, env=environment)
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
    figures.save(figures.training_curves(pd.read_csv(history_csv), selected, seed), training_stem)
    record = json.loads(Path(quantiles_json).read_text())
    qs = {a: float(v["q_hat"]) for a, v in record["quantiles"].items()}
    scores = pd.read_csv(calibration_csv, usecols=["score"]).score.to_numpy()
    figures.save(figures.score_histogram(scores, qs, seed), scores_stem)


def stem(path: str) -> str:
    """``results/tables/table1.csv`` -> ``results/tables/table1``: the files of one output share a stem."""
    return str(Path(path).with_suffix(""))
