from hjcp.pipeline.jobs import evaluate_job, job

with job(snakemake, uses_torch=True):
    wc, p = snakemake.wildcards, snakemake.params
    controller = wc.get("controller", "nominal")
    alpha = float(wc.alpha) if "alpha" in wc.keys() else None
    evaluate_job(controller, snakemake.input.get("members", []), snakemake.input.get("quantiles", []),
                 snakemake.output.cell, alpha=alpha, trials=p.trials, seed=p.seed, env=p.env, device=p.device,
                 stream_name=p.get("stream_name", "evaluation"))
