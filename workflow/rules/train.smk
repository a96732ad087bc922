rule train:
    """One ensemble member per seed: DDPG on the discounted HJ safety backup."""
    output:
        member=f"{R}/members/seed{{seed}}.pt",
        curve=f"{R}/members/seed{{seed}}.train.csv",
    log:
        f"{R}/logs/train/seed{{seed}}.log",
    benchmark:
        f"{R}/benchmarks/train/seed{{seed}}.tsv"
    # Members gate every later stage, so a free core trains the next one before it does anything else; they
    # train in seed order, so that the subsets jobs without the highest seeds start while those train.
    priority: train_priority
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
