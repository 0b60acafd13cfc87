# Stage 4: tidy episode table, summaries with bootstrap CIs, paired Holm-corrected tests.


rule stats:
    input:
        tables=evaluation_outputs("csv"),
    output:
        episodes=keep_last_good(LAYOUT.episodes()),
        summary=in_report(keep_last_good(LAYOUT.summary()), "summary"),
        tests=in_report(keep_last_good(LAYOUT.tests()), "tests"),
        # the code records beside the tables (pdtorch.identity.sidecar)
        codes=[
            keep_last_good(code_sidecar(t))
            for t in (LAYOUT.episodes(), LAYOUT.summary(), LAYOUT.tests())
        ],
    log:
        LAYOUT.log("stats"),
    benchmark:
        LAYOUT.benchmark("stats")
    priority: PRIORITY["stats"]
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        seed=config["seed"],
        resamples=config["stats"]["resamples"],
        confidence=config["stats"]["confidence"],
        # every evaluation's classes' code hashes
        code=as_key(RUN_CODE),
        config=CONFIG,
    shell:
        "pdtorch stats --config {params.config} --tables {input.tables}"
        " --out-episodes {output.episodes} --out-summary {output.summary}"
        " --out-tests {output.tests} --resamples {params.resamples}"
        " --confidence {params.confidence} --threads {threads} > {log} 2>&1"
