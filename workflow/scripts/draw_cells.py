from hjcp.pipeline.ensemble_jobs import draw_cells_job
from hjcp.pipeline.jobs import job

with job(snakemake, uses_torch=True):
    i, p = snakemake.input, snakemake.params
    draw_cells_job(i.members, i.calibrations, snakemake.output.cells, seeds=p.seeds, draws=p.draws, alpha=p.alpha,
                   trials=p.trials, evaluation_seed=p.evaluation_seed, strategies=p.strategies, modes=p.modes,
                   n_joint=p.n_joint, closed_loop=p.closed_loop, n_cal=p.n_cal, horizon=p.horizon, env=p.env,
                   device=p.device)
