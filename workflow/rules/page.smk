# The results page: every table and figure that `all` builds, on one self-contained HTML page
# (its inputs: page_tables and page_figures in common.smk).


rule results_page:
    """One HTML page with every table and figure of the run, its commit, its config and the machine."""
    input:
        tables=page_tables,
        figures=page_figures,
        template="src/hjcp/templates/results.html.j2",  # not code, so no code digest sees it change
    output:
        RESULTS_PAGE,
    log:
        f"{R}/logs/results_page.log",
    benchmark:
        f"{R}/benchmarks/results_page.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        # the page shows the config, but it is no parameter: a key that changes no output reruns nothing
        commit=checkout_commit(workflow.basedir),
        code=library_code("hjcp.report.page:results_page_job"),
    script:
        "../scripts/results_page.py"
