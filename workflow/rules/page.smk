# The results page: every table and figure that `all` builds, on one self-contained HTML page
# (hjcp.pipeline.plan.Plan.page_tables and page_figures).


rule results_page:
    """One HTML page with every table and figure of the run, its commit, its config and the machine."""
    input:
        unpack(inputs("results_page")),
    output:
        **outputs("results_page"),
    log:
        L.log(None, "results_page"),
    benchmark:
        L.benchmark(None, "results_page")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        # the page shows the config, but it is no parameter: a key that changes no output reruns nothing
        commit=checkout_commit(workflow.basedir),
        code=library_code("hjcp.report.page:results_page_job"),
    script:
        "../scripts/results_page.py"
