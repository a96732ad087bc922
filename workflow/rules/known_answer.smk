# A system whose true safe set and grid value are known gets the known-answer report.
if SYSTEM in KNOWN_ANSWER_SYSTEMS:
    STAGE_OUTPUTS += [f"{R}/known_answer/summary.{ext}" for ext in ("csv", "md")] + [
        f"{R}/known_answer/safe_sets.{ext}" for ext in ("pdf", "png")
    ]


rule known_answer:
    """The members against the system's known answer: IoU with the true safe set, coverage against the
    grid value, and Algorithm 1's violation beside the unavoidable share (only for such systems); and a
    figure of each member's learned safe set against the true one."""
    input:
        members=[member_file(s) for s in SEEDS],
        quantiles=[quantile_file(s, TABLE_ALPHA) for s in SEEDS],
        cells=[cell_file(f"member{s}", TABLE_ALPHA) for s in SEEDS],
        nominal=cell_file("nominal", None),
    output:
        report(
            multiext(f"{R}/known_answer/summary", ".csv", ".md"),
            category="Known answer",
            caption="../report/known_answer.rst",
        ),
        figure_files(
            f"{R}/known_answer/safe_sets", category="Known answer", caption="../report/known_answer_safe_sets.rst"
        ),
    log:
        f"{R}/logs/known_answer.log",
    benchmark:
        f"{R}/benchmarks/known_answer.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=SEEDS,
        alpha=float(TABLE_ALPHA),
        n_cal=config["calibration"]["n_cal"],
        horizon=config["calibration"]["horizon"],
        trials=TRIALS,
        evaluation_seed=config["evaluation"]["seed"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:known_answer_job"),
    script:
        "../scripts/known_answer.py"
