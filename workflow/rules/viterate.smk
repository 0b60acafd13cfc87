# Stage 2: fuzzy V-iteration to ||dV||_inf <= epsilon, per system.


rule viterate:
    input:
        transitions=rules.sample.output.transitions,
    output:
        vfunction=LAYOUT.vfunction("{system}"),
        summary=LAYOUT.viteration_summary("{system}"),
    log:
        LAYOUT.log("viterate", "{system}"),
    benchmark:
        LAYOUT.benchmark("viterate", "{system}")
    # Two threads on a large grid (pdtorch.plan.viterate_threads; a profile's set-threads
    # overrides it). The scheduler maximises
    # the sum of the priorities of the jobs it starts and a two-thread job starts only when
    # both cores are free: its priority beats any two one-thread jobs', so the V-iterations
    # run first instead of waiting for a gap that never comes.
    priority: PRIORITY["viterate"]
    conda:
        "../envs/pdtorch.yaml"
    threads: lambda wc: viterate_threads(config, wc.system)
    resources:
        mem_mb=8000,
        runtime=120,
    params:
        # sampling key + the viteration block (epsilon, max_iterations)
        key=lambda wc: as_key(pdtorch.config.viteration_key(config, wc.system)),
        code=lambda wc: as_key(pdtorch.config.viteration_code(config, wc.system)),
        config=CONFIG,
    shell:
        "pdtorch viterate --config {params.config} --system {wildcards.system}"
        " --transitions {input.transitions} --out {output.vfunction} --summary {output.summary}"
        " --threads {threads} --progress > {log} 2>&1"
