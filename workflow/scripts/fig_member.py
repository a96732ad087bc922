from pathlib import Path

from hjcp.jobs import stem, job, member_figures_job

with job(snakemake):
    i, o, p = snakemake.input, snakemake.output, snakemake.params

    def stem_of(files, seed, kind):
        return stem(next(f for f in files if Path(f).name.startswith(f"member{seed}_{kind}.")))

    for k, seed in enumerate(p.seeds):
        member_figures_job(i.members[k], i.histories[k], i.calibrations[k], i.quantiles[k],
                           stem_of(o.training, seed, "training"), stem_of(o.scores, seed, "scores"), seed=int(seed))
