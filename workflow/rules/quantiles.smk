rule quantile:
    """q_hat(alpha) of one member at one alpha; one file per alpha so that a new alpha adds jobs only."""
    input:
        f"{R}/calibration/seed{{seed}}.csv",
    output:
        quantile_file("{seed}", "{alpha}"),
    params:
        alpha=lambda wc: float(wc.alpha),
        n_cal=config["calibration"]["n_cal"],
        code=library_code("hjcp.pipeline.jobs:quantile_job"),
    log:
        f"{R}/logs/quantiles/seed{{seed}}_alpha{{alpha}}.log",
    benchmark:
        f"{R}/benchmarks/quantiles/seed{{seed}}_alpha{{alpha}}.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/quantile.py"


rule quantiles:
    """All of one member's quantiles in one JSON file, with Lemma 1's coverage law."""
    input:
        lambda wc: [quantile_file(wc.seed, a) for a in ALPHAS],
    output:
        f"{R}/quantiles/seed{{seed}}.json",
    params:
        code=library_code("hjcp.pipeline.jobs:quantiles_job"),
    log:
        f"{R}/logs/quantiles/seed{{seed}}.log",
    benchmark:
        f"{R}/benchmarks/quantiles/seed{{seed}}.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/quantiles.py"


rule ensemble_quantiles:
    """One ensemble's quantiles in a calibration mode other than the paper's, at one alpha (one file each,
    as for the members, so that a new alpha adds jobs only)."""
    input:
        unpack(ensemble_quantile_inputs),
    output:
        ensemble_quantile_file("{subset}", "{mode}", "{alpha}"),
    wildcard_constraints:
        subset=SUBSET_PATTERN,
        mode=MODE_SUFFIX_PATTERN,
    params:
        seeds=lambda wc: list(parse_subset(wc.subset)),
        n_cal=config["calibration"]["n_cal"],
        code=library_code("hjcp.pipeline.jobs:ensemble_quantiles_job"),
    log:
        f"{R}/logs/quantiles/ensemble{{subset}}_{{mode}}_alpha{{alpha}}.log",
    benchmark:
        f"{R}/benchmarks/quantiles/ensemble{{subset}}_{{mode}}_alpha{{alpha}}.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/ensemble_quantiles.py"
