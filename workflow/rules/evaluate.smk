rule evaluate_nominal:
    """pi_nom alone on the evaluation trials; it does not depend on alpha."""
    output:
        cell_file("nominal", None),
    log:
        f"{R}/logs/eval/nominal.log",
    benchmark:
        f"{R}/benchmarks/eval/nominal.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        trials=config["evaluation"]["trials"],
        seed=config["evaluation"]["seed"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:evaluate_job"),
    script:
        "../scripts/evaluate.py"


rule evaluate:
    """One controller, a member (Algorithm 1) or an ensemble (Algorithm 2), at every alpha: a cell of
    per-trial outcomes for each, and the coverage audit's (b) states of each (one nominal step per trial,
    drawn uniformly, with the member whose bound released pi_nom), so that the audit reruns no filter. One job
    per controller, not per cell: a cell's rollouts take about 1 s, and a job's start (torch's import) about
    2 s more. Adding an alpha therefore reruns every controller's job, and what reads its cells."""
    input:
        unpack(controller_inputs),
    output:
        cells=[cell_file("{controller}", alpha) for alpha in ALPHAS],
        deployed=[deployed_file("{controller}", alpha) for alpha in ALPHAS],
    log:
        f"{R}/logs/eval/{{controller}}.log",
    benchmark:
        f"{R}/benchmarks/eval/{{controller}}.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        quantiles=lambda wc: quantiles_by_alpha(wc.controller),
        cells=lambda wc: cells_by_alpha(wc.controller),
        deployed=lambda wc: deployed_by_alpha(wc.controller),
        trials=config["evaluation"]["trials"],
        seed=config["evaluation"]["seed"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:evaluate_controller_job"),
    script:
        "../scripts/evaluate_controller.py"


rule evaluate_selection:
    """A member at one alpha on the selection stream: trials disjoint from the evaluation cells, on which
    Table 2 chooses each group's best member before it reports that member's evaluation cells."""
    input:
        unpack(policy_inputs),
    output:
        f"{R}/eval/selection/{{controller}}/alpha{{alpha}}.csv",
    log:
        f"{R}/logs/eval/selection_{{controller}}_alpha{{alpha}}.log",
    benchmark:
        f"{R}/benchmarks/eval/selection_{{controller}}_alpha{{alpha}}.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        trials=config["evaluation"]["trials"],
        seed=config["evaluation"]["seed"],
        env=ENV,
        device=DEVICE,
        stream_name="selection",
        code=library_code("hjcp.pipeline.jobs:evaluate_job"),
    script:
        "../scripts/evaluate.py"


rule eval_summary:
    """One row per cell with Wilson intervals."""
    input:
        evaluation_cells(),
    output:
        report(f"{R}/eval/summary.csv", category="Evaluation", caption="../report/summary.rst"),
    log:
        f"{R}/logs/eval/summary.log",
    benchmark:
        f"{R}/benchmarks/eval/summary.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        trials=TRIALS,
        code=library_code("hjcp.pipeline.jobs:summary_job"),
    script:
        "../scripts/summarize.py"
