rule train:
    """One ensemble member per seed: DDPG on the discounted HJ safety backup."""
    output:
        **outputs("train", "seed"),
    log:
        L.log("train", "seed{seed}"),
    benchmark:
        L.benchmark("train", "seed{seed}")
    # Members gate every later stage, so a free core trains the next one before it does anything else; they
    # train in seed order, so that the subsets jobs without the highest seeds start while those train.
    priority: lambda wildcards: PLAN.train_priority(wildcards.seed)
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    resources:
        runtime=30,
        mem_mb=2000,
    params:
        train=TRAIN,
        selection=SELECTION,
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:train_job"),
    script:
        "../scripts/train.py"
