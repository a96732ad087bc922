rule certify:
    """Theorem 1 for one policy at certify.alpha, on fresh trials for each N_cert."""
    input:
        unpack(inputs("certify")),
    output:
        **outputs("certify", "controller", "alpha"),
    log:
        L.log("certify", "{controller}_alpha{alpha}"),
    benchmark:
        L.benchmark("certify", "{controller}_alpha{alpha}")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        n_cert=config["certify"]["n_cert"],
        delta=config["certify"]["delta"],
        seed=config["certify"]["seed"],
        env=ENV,
        code=library_code("hjcp.pipeline.jobs:certify_job"),
        device=DEVICE,
    script:
        "../scripts/certify.py"


rule certify_summary:
    input:
        unpack(inputs("certify_summary")),
    output:
        summary=report(outputs("certify_summary")["summary"], category="Certification", caption="../report/certify.rst"),
    log:
        L.log("certify", "summary"),
    benchmark:
        L.benchmark("certify", "summary")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        n_cert=config["certify"]["n_cert"],
        code=library_code("hjcp.pipeline.jobs:certify_summary_job"),
    script:
        "../scripts/certify_summary.py"
