# Figs. 2, 3b and 4 draw the full ensemble under the first configured strategy in the registry's
# order (the paper's multiple), in the paper's mode; Fig. 3a sets every configured strategy and
# calibration mode side by side.
MAIN_STRATEGY = TABLE_STRATEGIES[0]
ENSEMBLE_MAIN = f"ensemble{FULL}_{MAIN_STRATEGY}"
ENSEMBLE_BY_STRATEGY = {configuration_label(c): f"ensemble{FULL}_{c}" for c in CONFIGURATIONS}


rule fig2_robustness:
    input:
        [cell_file(c, a) for c in [ENSEMBLE_MAIN] + MEMBER_CONTROLLERS for a in ALPHAS],
    output:
        figure_files(f"{R}/figures/fig2_robustness", category="Figures",
               caption="../report/fig2.rst"),
    params:
        controllers=[ENSEMBLE_MAIN] + MEMBER_CONTROLLERS,
        titles=[f"ensemble {FULL} ({MAIN_STRATEGY})"] + [f"member {s}" for s in SEEDS],
        trials=TRIALS,
        code=library_code("hjcp.jobs:robustness_figure_job"),
    log:
        f"{R}/logs/figures/fig2_robustness.log",
    benchmark:
        f"{R}/benchmarks/figures/fig2_robustness.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/fig_robustness.py"


rule member_curves:
    """Each member's violation and success across alpha, with the curve's quality rule marked."""
    input:
        [cell_file(c, a) for c in MEMBER_CONTROLLERS for a in ALPHAS],
    output:
        figure_files(f"{R}/figures/member_curves", category="Members",
               caption="../report/member_curves.rst"),
    params:
        controllers=MEMBER_CONTROLLERS,
        titles=[f"member {s}" for s in SEEDS],
        max_violation=config["quality"]["max_violation"],
        trials=TRIALS,
        code=library_code("hjcp.jobs:alpha_curves_figure_job"),
    log:
        f"{R}/logs/figures/member_curves.log",
    benchmark:
        f"{R}/benchmarks/figures/member_curves.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/fig_member_curves.py"


rule fig3a_strategies:
    input:
        [cell_file(c, a) for c in ENSEMBLE_BY_STRATEGY.values() for a in ALPHAS],
    output:
        figure_files(f"{R}/figures/fig3a_strategies", category="Figures",
               caption="../report/fig3a.rst"),
    params:
        controllers=ENSEMBLE_BY_STRATEGY,
        trials=TRIALS,
        code=library_code("hjcp.jobs:strategies_figure_job"),
    log:
        f"{R}/logs/figures/fig3a_strategies.log",
    benchmark:
        f"{R}/benchmarks/figures/fig3a_strategies.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/fig_strategies.py"


rule fig3b_certificate:
    input:
        f"{R}/certify/{ENSEMBLE_MAIN}_alpha{CERT_ALPHA}.csv",
    output:
        figure_files(f"{R}/figures/fig3b_certificate", category="Figures",
               caption="../report/fig3b.rst"),
    params:
        policy=ENSEMBLE_MAIN,
        n_cert=config["certify"]["n_cert"],
        code=library_code("hjcp.jobs:certificate_figure_job"),
    log:
        f"{R}/logs/figures/fig3b_certificate.log",
    benchmark:
        f"{R}/benchmarks/figures/fig3b_certificate.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/fig_certificate.py"


rule fig4_env:
    input:
        members=[member_file(s) for s in SEEDS],
        quantiles=[quantile_file(s, TABLE_ALPHA) for s in SEEDS],
    output:
        figure_files(f"{R}/figures/fig4_env", category="Figures", caption="../report/fig4.rst"),
    params:
        seeds=SEEDS,
        alpha=float(TABLE_ALPHA),
        strategy=MAIN_STRATEGY,
        env=ENV,
        figure_seed=config["figures"]["env_seed"],
        device=DEVICE,
        code=library_code("hjcp.jobs:environment_figure_job"),
    log:
        f"{R}/logs/figures/fig4_env.log",
    benchmark:
        f"{R}/benchmarks/figures/fig4_env.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/fig_env.py"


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
        training=figure_files(f"{R}/figures/member{{seed}}_training", category="Members",
                        subcategory="Training", caption="../report/member_training.rst"),
        scores=figure_files(f"{R}/figures/member{{seed}}_scores", category="Members",
                      subcategory="Calibration", caption="../report/member_scores.rst"),
    params:
        code=library_code("hjcp.jobs:member_figures_job"),
    log:
        f"{R}/logs/figures/member{{seed}}.log",
    benchmark:
        f"{R}/benchmarks/figures/member{{seed}}.tsv"
    threads: 1
    conda:
        "../envs/hjcp.yaml"
    script:
        "../scripts/fig_member.py"
