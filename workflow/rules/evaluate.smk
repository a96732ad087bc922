rule evaluate_nominal:
    """pi_nom alone on the evaluation trials; it does not depend on alpha."""
    output:
        **outputs("evaluate_nominal"),
    log:
        L.log("eval", "nominal"),
    benchmark:
        L.benchmark("eval", "nominal")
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
        unpack(inputs("evaluate")),
    output:
        **outputs("evaluate", "controller"),
    log:
        L.log("eval", "{controller}"),
    benchmark:
        L.benchmark("eval", "{controller}")
    wildcard_constraints:
        **rule_patterns("evaluate"),
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        trials=config["evaluation"]["trials"],
        seed=config["evaluation"]["seed"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:evaluate_controller_job"),
    script:
        "../scripts/evaluate_controller.py"


# A controller in a mode calibrated by rollouts: at the alphas at which `all` runs it, and at the rest of the grid
# (the deployment target's; evaluation.rollout_every_alpha).
use rule evaluate as evaluate_rollout with:
    input:
        unpack(inputs("evaluate_rollout")),
    output:
        **outputs("evaluate_rollout", "controller"),
    wildcard_constraints:
        **rule_patterns("evaluate_rollout"),


if PLAN.grid_alphas:

    use rule evaluate as evaluate_rollout_grid with:
        input:
            unpack(inputs("evaluate_rollout_grid")),
        output:
            **outputs("evaluate_rollout_grid", "controller"),
        log:
            L.log("eval", "{controller}_grid"),
        benchmark:
            L.benchmark("eval", "{controller}_grid")
        wildcard_constraints:
            **rule_patterns("evaluate_rollout_grid"),


rule evaluate_selection:
    """A member at one alpha on the selection stream: trials disjoint from the evaluation cells, on which
    Table 2 chooses each group's best member before it reports that member's evaluation cells."""
    input:
        unpack(inputs("evaluate_selection")),
    output:
        **outputs("evaluate_selection", "controller", "alpha"),
    log:
        L.log("eval", "selection_{controller}_alpha{alpha}"),
    benchmark:
        L.benchmark("eval", "selection_{controller}_alpha{alpha}")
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
        unpack(inputs("eval_summary")),
    output:
        summary=report(outputs("eval_summary")["summary"], category="Evaluation", caption="../report/summary.rst"),
    log:
        L.log("eval", "summary"),
    benchmark:
        L.benchmark("eval", "summary")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        trials=PLAN.trials,
        code=library_code("hjcp.pipeline.jobs:summary_job"),
    script:
        "../scripts/summarize.py"
