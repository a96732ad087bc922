# Figs. 2, 3b and 4 draw the full ensemble under the first configured strategy in the registry's order (the
# paper's multiple), in the paper's mode; Fig. 3a sets every configured strategy and calibration mode side by
# side. Every figure is registered once, with its caption, in hjcp.report.figures.FIGURES.


rule cell_figure:
    """One figure drawn from its controllers' cells at every alpha (hjcp.pipeline.plan.Plan.cell_figures)."""
    input:
        unpack(inputs("cell_figure")),
    output:
        figure=reported_figure(
            outputs("cell_figure", "figure")["figure"], "fig2_robustness", caption="../report/figures/cell_figure.rst"
        ),
    log:
        L.log("figures", "{figure}"),
    benchmark:
        L.benchmark("figures", "{figure}")
    wildcard_constraints:
        **rule_patterns("cell_figure"),
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        args=lambda wildcards: PLAN.cell_figures()[wildcards.figure]["args"],
        trials=PLAN.trials,
        code=library_code("hjcp.pipeline.report_jobs:cell_figure_job"),
    script:
        "../scripts/cell_figure.py"


rule fig3b_certificate:
    input:
        unpack(inputs("fig3b_certificate")),
    output:
        figure=reported_figure(outputs("fig3b_certificate")["figure"], "fig3b_certificate"),
    log:
        L.log("figures", "fig3b_certificate"),
    benchmark:
        L.benchmark("figures", "fig3b_certificate")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        policy=PLAN.ensemble_main,
        n_cert=config["certify"]["n_cert"],
        code=library_code("hjcp.pipeline.report_jobs:certificate_figure_job"),
    script:
        "../scripts/fig_certificate.py"


rule fig4_env:
    input:
        unpack(inputs("fig4_env")),
    output:
        figure=reported_figure(outputs("fig4_env")["figure"], "fig4_env"),
    log:
        L.log("figures", "fig4_env"),
    benchmark:
        L.benchmark("figures", "fig4_env")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=PLAN.seeds,
        alpha=float(PLAN.table_alpha),
        strategy=PLAN.main_strategy,
        env=ENV,
        figure_seed=config["figures"]["env_seed"],
        device=DEVICE,
        code=library_code("hjcp.pipeline.report_jobs:environment_figure_job"),
    script:
        "../scripts/fig_env.py"


rule value_slice:
    """Each member's V, V - q_hat and rollout V* over the ego's position in Fig. 4's scene."""
    input:
        unpack(inputs("value_slice")),
    output:
        figure=reported_figure(outputs("value_slice")["figure"], "value_slice"),
    log:
        L.log("figures", "value_slice"),
    benchmark:
        L.benchmark("figures", "value_slice")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=PLAN.seeds,
        alpha=float(PLAN.table_alpha),
        env=ENV,
        figure_seed=config["figures"]["env_seed"],
        horizon=config["calibration"]["horizon"],
        device=DEVICE,
        code=library_code("hjcp.pipeline.report_jobs:value_slice_job"),
    script:
        "../scripts/fig_value_slice.py"


rule member_figures:
    """One member's training curves and calibration scores. A job per member, though its start costs more than
    its figures: it runs while the last member trains, when the other core has little else to do. In one job
    for every member, they waited for the last member and added to the run's end."""
    input:
        unpack(inputs("member_figures")),
    output:
        training=reported_figure(outputs("member_figures", "seed")["training"], "member_training"),
        scores=reported_figure(outputs("member_figures", "seed")["scores"], "member_scores"),
    log:
        L.log("figures", "member{seed}"),
    benchmark:
        L.benchmark("figures", "member{seed}")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        code=library_code("hjcp.pipeline.report_jobs:member_figures_job"),
    script:
        "../scripts/fig_member.py"
