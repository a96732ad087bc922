# The findings (hjcp.report.findings): each claim of the results section as a sentence from this run's tables,
# worded by its test; and, where the config names a reference run, each headline rate tested against it.


rule findings:
    """results/findings.md: the run's findings, generated from its tables."""
    input:
        unpack(inputs("findings")),
    output:
        findings=report(outputs("findings")["findings"], category="Findings"),
    log:
        L.log(None, "findings"),
    benchmark:
        L.benchmark(None, "findings")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        code=library_code("hjcp.report.findings:findings_job"),
    script:
        "../scripts/findings.py"


rule compare_reference:
    """results/comparison.{csv,md}: each headline rate of this run against the reference run's."""
    input:
        unpack(inputs("compare_reference")),
    output:
        **outputs("compare_reference"),
    log:
        L.log(None, "compare_reference"),
    benchmark:
        L.benchmark(None, "compare_reference")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        reference=PLAN.reference,
        code=library_code("hjcp.report.compare:compare_job"),
    script:
        "../scripts/compare_reference.py"
