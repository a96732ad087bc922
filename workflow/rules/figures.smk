# Figs. 2, 3b and 4 draw the full ensemble under the first configured strategy in the registry's
# order (the paper's multiple), in the paper's mode; Fig. 3a sets every configured strategy and
# calibration mode side by side.
MAIN_STRATEGY = TABLE_STRATEGIES[0]
ENSEMBLE_MAIN = f"ensemble{FULL}_{MAIN_STRATEGY}"
ENSEMBLE_BY_STRATEGY = {configuration_label(c): f"ensemble{FULL}_{c}" for c in CONFIGURATIONS}


# Figures drawn from the evaluation cells: each is one function of hjcp.report.figures.CELL_FIGURES, called on
# the summary of the cells of the controllers in "read", with "args"; one entry here adds one, and the rule
# cell_figure draws every one. The caption is the report's (workflow/report/cell_figure.rst renders it).
CELL_FIGURES = {
    "fig2_robustness": {
        "draw": "robustness",
        "read": [ENSEMBLE_MAIN] + MEMBER_CONTROLLERS,
        "args": {
            "controllers": [ENSEMBLE_MAIN] + MEMBER_CONTROLLERS,
            "titles": [f"ensemble {FULL} ({MAIN_STRATEGY})"] + [f"member {s}" for s in SEEDS],
        },
        "caption": "Violation (blue) and success (orange) rates across alpha for the ensemble (multiple) and each member, with 95% Wilson intervals (the paper's Figure 2).",
    },
    "member_curves": {
        "draw": "alpha_curves",
        "read": MEMBER_CONTROLLERS,
        "args": {
            "controllers": MEMBER_CONTROLLERS,
            "titles": [f"member {s}" for s in SEEDS],
            "max_violation": config["quality"]["max_violation"],
        },
        "caption": "Each member under Algorithm 1 across the alpha grid: violation (blue) and success (orange) rates with 95% Wilson intervals, on the evaluation trials. The dashed line is the quality bar's violation bound (``quality.max_violation``); the dotted line marks the alpha of highest success among the alphas within it. ``python -m hjcp.lab.probes quality`` makes the same choice on a selection stream and reports it on a disjoint one.",
    },
    "fig3a_strategies": {
        "draw": "strategies",
        "read": list(ENSEMBLE_BY_STRATEGY.values()),
        "args": {"controllers": ENSEMBLE_BY_STRATEGY},
        "caption": "The full ensemble's switching strategies (single, multiple) in each calibration mode across alpha: line plots with 95% Wilson intervals, and the paper's radar form (Figure 3a).",
    },
}


rule cell_figure:
    """One figure of CELL_FIGURES, from its controllers' cells at every alpha."""
    input:
        lambda wc: [cell_file(c, a) for c in CELL_FIGURES[wc.figure]["read"] for a in ALPHAS],
    output:
        figure_files(f"{R}/figures/{{figure}}", category="Figures", caption="../report/cell_figure.rst"),
    log:
        f"{R}/logs/figures/{{figure}}.log",
    benchmark:
        f"{R}/benchmarks/figures/{{figure}}.tsv"
    wildcard_constraints:
        figure="|".join(CELL_FIGURES),
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        draw=lambda wc: CELL_FIGURES[wc.figure]["draw"],
        args=lambda wc: CELL_FIGURES[wc.figure]["args"],
        caption=lambda wc: CELL_FIGURES[wc.figure]["caption"],
        trials=TRIALS,
        code=library_code("hjcp.pipeline.report_jobs:cell_figure_job"),
    script:
        "../scripts/cell_figure.py"


rule fig3b_certificate:
    input:
        f"{R}/certify/{ENSEMBLE_MAIN}_alpha{CERT_ALPHA}.csv",
    output:
        figure_files(f"{R}/figures/fig3b_certificate", category="Figures", caption="../report/fig3b.rst"),
    log:
        f"{R}/logs/figures/fig3b_certificate.log",
    benchmark:
        f"{R}/benchmarks/figures/fig3b_certificate.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        policy=ENSEMBLE_MAIN,
        n_cert=config["certify"]["n_cert"],
        code=library_code("hjcp.pipeline.report_jobs:certificate_figure_job"),
    script:
        "../scripts/fig_certificate.py"


rule fig4_env:
    input:
        members=[member_file(s) for s in SEEDS],
        quantiles=[quantile_file(s, TABLE_ALPHA) for s in SEEDS],
    output:
        figure_files(f"{R}/figures/fig4_env", category="Figures", caption="../report/fig4.rst"),
    log:
        f"{R}/logs/figures/fig4_env.log",
    benchmark:
        f"{R}/benchmarks/figures/fig4_env.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=SEEDS,
        alpha=float(TABLE_ALPHA),
        strategy=MAIN_STRATEGY,
        env=ENV,
        figure_seed=config["figures"]["env_seed"],
        device=DEVICE,
        code=library_code("hjcp.pipeline.report_jobs:environment_figure_job"),
    script:
        "../scripts/fig_env.py"


rule value_slice:
    """Each member's V, V - q_hat and rollout V* over the ego's position in Fig. 4's scene."""
    input:
        members=[member_file(s) for s in SEEDS],
        quantiles=[quantile_file(s, TABLE_ALPHA) for s in SEEDS],
    output:
        figure_files(f"{R}/figures/value_slice", category="Figures", caption="../report/value_slice.rst"),
    log:
        f"{R}/logs/figures/value_slice.log",
    benchmark:
        f"{R}/benchmarks/figures/value_slice.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=SEEDS,
        alpha=float(TABLE_ALPHA),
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
        member=member_file("{seed}"),
        history=f"{R}/members/seed{{seed}}.train.csv",
        calibration=f"{R}/calibration/seed{{seed}}.csv",
        quantiles=f"{R}/quantiles/seed{{seed}}.json",
    output:
        training=figure_files(
            f"{R}/figures/member{{seed}}_training",
            category="Members",
            subcategory="Training",
            caption="../report/member_training.rst",
        ),
        scores=figure_files(
            f"{R}/figures/member{{seed}}_scores",
            category="Members",
            subcategory="Calibration",
            caption="../report/member_scores.rst",
        ),
    log:
        f"{R}/logs/figures/member{{seed}}.log",
    benchmark:
        f"{R}/benchmarks/figures/member{{seed}}.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        code=library_code("hjcp.pipeline.report_jobs:member_figures_job"),
    script:
        "../scripts/fig_member.py"
