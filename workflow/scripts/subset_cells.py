from hjcp.pipeline.ensemble_jobs import subset_cells_job
from hjcp.pipeline.jobs import job

with job(snakemake, uses_torch=True):
    i, p = snakemake.input, snakemake.params
    subset_cells_job(i.members, i.calibrations, snakemake.output.cells, seeds=p.seeds, size=int(snakemake.wildcards.size),
                     last=int(snakemake.wildcards.last), alpha=p.alpha, trials=p.trials,
                     evaluation_seed=p.evaluation_seed, strategies=p.strategies, modes=p.modes,
                     n_joint=p.n_joint, n_cal=p.n_cal, env=p.env, device=p.device, joint_csvs=i.joint,
                     horizon=p.horizon, cells=i.cells)
