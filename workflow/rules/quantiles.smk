rule quantile:
    """q_hat(alpha) of one member at one alpha; one file per alpha so that a new alpha adds jobs only."""
    input:
        f"{R}/calibration/seed{{seed}}.csv",
    output:
        quantile_file("{seed}", "{alpha}"),
    params:
        alpha=lambda wc: float(wc.alpha),
        n_cal=config["calibration"]["n_cal"],
        code=library_code("hjcp.jobs:quantile_job"),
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
        code=library_code("hjcp.jobs:quantiles_job"),
    log:
        f"{R}/logs/quantiles/seed{{seed}}.log",
    benchmark:
        f"{R}/benchmarks/quantiles/seed{{seed}}.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/quantiles.py"
