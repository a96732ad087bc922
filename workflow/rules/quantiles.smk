rule quantile:
    """q_hat(alpha) of one member at one alpha; one file per alpha so that a new alpha adds jobs only."""
    input:
        f"{R}/calibration/seed{{seed}}.csv",
    output:
        quantile_file("{seed}", "{alpha}"),
    log:
        f"{R}/logs/quantiles/seed{{seed}}_alpha{{alpha}}.log",
    benchmark:
        f"{R}/benchmarks/quantiles/seed{{seed}}_alpha{{alpha}}.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=lambda wc: float(wc.alpha),
        n_cal=config["calibration"]["n_cal"],
        code=library_code("hjcp.pipeline.jobs:quantile_job"),
    script:
        "../scripts/quantile.py"


rule quantiles:
    """All of one member's quantiles in one JSON file, with Lemma 1's coverage law."""
    input:
        lambda wc: [quantile_file(wc.seed, a) for a in ALPHAS],
    output:
        f"{R}/quantiles/seed{{seed}}.json",
    log:
        f"{R}/logs/quantiles/seed{{seed}}.log",
    benchmark:
        f"{R}/benchmarks/quantiles/seed{{seed}}.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        code=library_code("hjcp.pipeline.jobs:quantiles_job"),
    script:
        "../scripts/quantiles.py"


rule ensemble_quantiles:
    """One ensemble's quantiles in a calibration mode other than the paper's, at one alpha (one file each,
    as for the members, so that a new alpha adds jobs only)."""
    input:
        unpack(ensemble_quantile_inputs),
    output:
        ensemble_quantile_file("{subset}", "{mode}", "{alpha}"),
    log:
        f"{R}/logs/quantiles/ensemble{{subset}}_{{mode}}_alpha{{alpha}}.log",
    benchmark:
        f"{R}/benchmarks/quantiles/ensemble{{subset}}_{{mode}}_alpha{{alpha}}.tsv"
    wildcard_constraints:
        subset=SUBSET_PATTERN,
        mode=SCORE_MODE_PATTERN,
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=lambda wc: list(parse_subset(wc.subset)),
        n_cal=config["calibration"]["n_cal"],
        code=library_code("hjcp.pipeline.jobs:ensemble_quantiles_job"),
    script:
        "../scripts/ensemble_quantiles.py"


rule closed_loop_quantiles:
    """One member's or the full ensemble's quantiles in a mode calibrated by rollouts of the deployed filter
    (hjcp.safety.closed_loop), at every alpha: one job, so that torch and the members load once."""
    input:
        unpack(rollout_quantile_inputs),
    output:
        [owner_quantile_file("{owner}_{mode}", alpha) for alpha in ALPHAS],
    log:
        f"{R}/logs/quantiles/{{owner}}_{{mode}}.log",
    benchmark:
        f"{R}/benchmarks/quantiles/{{owner}}_{{mode}}.tsv"
    wildcard_constraints:
        owner=rf"member\d+|ensemble{SUBSET_PATTERN}",
        mode=ROLLOUT_MODE_PATTERN,
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=lambda wc: (
            controller_seeds(wc.owner)
            if wc.owner.startswith("member")
            else list(parse_subset(wc.owner[len("ensemble") :]))
        ),
        outs=lambda wc: {float(a): owner_quantile_file(f"{wc.owner}_{wc.mode}", a) for a in ALPHAS},
        settings=config["deployment"],
        horizon=config["calibration"]["horizon"],
        n_cal=config["calibration"]["n_cal"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.ensemble_jobs:closed_loop_job"),
    script:
        "../scripts/closed_loop_quantiles.py"
