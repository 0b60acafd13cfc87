# Stage 1: transitions on the fuzzy grid for the discrete action set, per system.


rule sample:
    output:
        transitions=LAYOUT.transitions("{system}"),
    log:
        LAYOUT.log("sample", "{system}"),
    benchmark:
        LAYOUT.benchmark("sample", "{system}")
    # first: everything else waits for it. One thread: a second one gained nothing here (the
    # double pendulum's 7.1 s with two, 6.8 s with one; the same bits), and two samples share
    # the two cores
    priority: PRIORITY["sample"]
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    params:
        # what the transition artifact depends on (params, grid, actions): nothing else re-runs it
        key=lambda wc: as_key(pdtorch.config.sampling_key(config, wc.system)),
        # the code hash of the system's class (pdtorch.identity): a dynamics edit re-runs it
        code=lambda wc: as_key(pdtorch.config.sampling_code(config, wc.system)),
        config=CONFIG,
    shell:
        "pdtorch sample --config {params.config} --system {wildcards.system} --out {output.transitions}"
        " --threads {threads} --progress > {log} 2>&1"
