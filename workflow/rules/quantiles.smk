rule quantile:
    """q_hat(alpha) of one member at one alpha; one file per alpha so that a new alpha adds jobs only."""
    input:
        unpack(inputs("quantile")),
    output:
        **outputs("quantile", "seed", "alpha"),
    log:
        L.log("quantiles", "seed{seed}_alpha{alpha}"),
    benchmark:
        L.benchmark("quantiles", "seed{seed}_alpha{alpha}")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=lambda wildcards: float(wildcards.alpha),
        n_cal=config["calibration"]["n_cal"],
        code=library_code("hjcp.pipeline.jobs:quantile_job"),
    script:
        "../scripts/quantile.py"


rule quantiles:
    """All of one member's quantiles in one JSON file, with Lemma 1's coverage law."""
    input:
        unpack(inputs("quantiles")),
    output:
        **outputs("quantiles", "seed"),
    log:
        L.log("quantiles", "seed{seed}"),
    benchmark:
        L.benchmark("quantiles", "seed{seed}")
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
        unpack(inputs("ensemble_quantiles")),
    output:
        **outputs("ensemble_quantiles", "subset", "mode", "alpha"),
    log:
        L.log("quantiles", "ensemble{subset}_{mode}_alpha{alpha}"),
    benchmark:
        L.benchmark("quantiles", "ensemble{subset}_{mode}_alpha{alpha}")
    wildcard_constraints:
        **rule_patterns("ensemble_quantiles"),
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=lambda wildcards: PLAN.subset_seeds(wildcards.subset),
        n_cal=config["calibration"]["n_cal"],
        code=library_code("hjcp.pipeline.jobs:ensemble_quantiles_job"),
    script:
        "../scripts/ensemble_quantiles.py"


rule closed_loop_quantiles:
    """One member's or the full ensemble's quantiles in a mode calibrated by rollouts of the deployed filter
    (hjcp.safety.closed_loop), at Plan.rollout_alphas (tables.alpha and certify.alpha, or every alpha with
    evaluation.rollout_every_alpha; closed_loop_quantiles_grid has the rest): one job, so that torch and the
    members load once."""
    input:
        unpack(inputs("closed_loop_quantiles")),
    output:
        **outputs("closed_loop_quantiles", "owner", "mode"),
    log:
        L.log("quantiles", "{owner}_{mode}"),
    benchmark:
        L.benchmark("quantiles", "{owner}_{mode}")
    wildcard_constraints:
        **rule_patterns("closed_loop_quantiles"),
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=lambda wildcards: PLAN.rollout_seeds(wildcards.owner),
        settings=CLOSED_LOOP,
        horizon=config["calibration"]["horizon"],
        n_cal=config["calibration"]["n_cal"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.ensemble_jobs:closed_loop_job"),
    script:
        "../scripts/closed_loop_quantiles.py"


if PLAN.grid_alphas:

    use rule closed_loop_quantiles as closed_loop_quantiles_grid with:
        input:
            unpack(inputs("closed_loop_quantiles_grid")),
        output:
            **outputs("closed_loop_quantiles_grid", "owner", "mode"),
        log:
            L.log("quantiles", "{owner}_{mode}_grid"),
        benchmark:
            L.benchmark("quantiles", "{owner}_{mode}_grid")
