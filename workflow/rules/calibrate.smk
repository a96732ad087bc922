rule calibrate:
    """Section 4.1.1: one visited state per q = 0 trajectory, its V* and its score; and the coverage audit's
    fresh calibration-like states of the member (kind (a); their own streams), which take about 1 s beside a
    job's start of about 3 s."""
    input:
        unpack(inputs("calibrate")),
    output:
        **outputs("calibrate", "seed"),
    log:
        L.log("calibrate", "seed{seed}"),
    benchmark:
        L.benchmark("calibrate", "seed{seed}")
    # Every quantile and cell of a member waits for its calibration.
    priority: 1
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    resources:
        runtime=15,
        mem_mb=3000,
    params:
        n_cal=config["calibration"]["n_cal"],
        n_fresh=config["coverage"]["n_fresh"],
        horizon=config["calibration"]["horizon"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:calibrate_job"),
    script:
        "../scripts/calibrate.py"
