# A system whose true safe set and grid value are known gets the known-answer report (in `all` for such a
# system: hjcp.pipeline.plan.Plan.all_outputs).


rule known_answer:
    """The members against the system's known answer: IoU with the true safe set, coverage against the
    grid value, and Algorithm 1's violation beside the unavoidable share (only for such systems); and a
    figure of each member's learned safe set against the true one."""
    input:
        unpack(inputs("known_answer")),
    output:
        summary=report(
            outputs("known_answer")["summary"], category="Known answer", caption="../report/known_answer.rst"
        ),
        figure=reported_figure(outputs("known_answer")["figure"], "safe_sets"),
    log:
        L.log(None, "known_answer"),
    benchmark:
        L.benchmark(None, "known_answer")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=PLAN.seeds,
        alpha=float(PLAN.table_alpha),
        n_cal=config["calibration"]["n_cal"],
        horizon=config["calibration"]["horizon"],
        trials=PLAN.trials,
        evaluation_seed=config["evaluation"]["seed"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:known_answer_job"),
    script:
        "../scripts/known_answer.py"
