# Stage 4: tidy episode table, summaries with bootstrap CIs, paired Holm-corrected tests.


rule stats:
    input:
        tables=evaluation_outputs("csv"),
    output:
        episodes=RESULTS / "episodes.csv",
        summary=in_report(RESULTS / "summary.csv", "summary"),
        tests=in_report(RESULTS / "tests.csv", "tests"),
    params:
        seed=config["seed"],
        resamples=config["stats"]["resamples"],
        confidence=config["stats"]["confidence"],
        config=CONFIG,
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/stats.log",
    benchmark:
        RESULTS / "benchmarks/stats.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    shell:
        "pdtorch stats --config {params.config} --tables {input.tables}"
        " --out-episodes {output.episodes} --out-summary {output.summary}"
        " --out-tests {output.tests} --resamples {params.resamples}"
        " --confidence {params.confidence} --threads {threads} > {log} 2>&1"
