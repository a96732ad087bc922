rule certify:
    """Theorem 1 for one policy at certify.alpha, on fresh trials for each N_cert."""
    input:
        unpack(policy_inputs),
    output:
        f"{R}/certify/{{controller}}_alpha{{alpha}}.csv",
    log:
        f"{R}/logs/certify/{{controller}}_alpha{{alpha}}.log",
    benchmark:
        f"{R}/benchmarks/certify/{{controller}}_alpha{{alpha}}.tsv"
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
        [f"{R}/certify/{p}_alpha{CERT_ALPHA}.csv" for p in CERT_POLICIES],
    output:
        report(f"{R}/certify/summary.csv", category="Certification", caption="../report/certify.rst"),
    log:
        f"{R}/logs/certify/summary.log",
    benchmark:
        f"{R}/benchmarks/certify/summary.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        n_cert=config["certify"]["n_cert"],
        code=library_code("hjcp.pipeline.jobs:certify_summary_job"),
    script:
        "../scripts/certify_summary.py"
