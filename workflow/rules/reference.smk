# Stage 2b: the reference optimum of a 2-D-state system with a reference block (pdtorch
# reference): V-iteration on the run's grid refined per axis with a fine action grid, at two
# resolutions, and the greedy policy rolled out from the run's initial states. Independent of
# the run's V-functions: it starts as soon as a core is free. It fails when the two
# resolutions disagree by more than the block's tolerance.


rule reference:
    output:
        table=keep_last_good(LAYOUT.reference("{system}")),
        # the code record of the classes that made the table (pdtorch.identity.sidecar)
        code=keep_last_good(code_sidecar(LAYOUT.reference("{system}"))),
        summary=keep_last_good(LAYOUT.reference("{system}", "json")),
    log:
        LAYOUT.log("reference", "{system}"),
    benchmark:
        LAYOUT.benchmark("reference", "{system}")
    wildcard_constraints:
        system=alternation(REFERENCED or ["-"]),
    priority: PRIORITY["reference"]
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    params:
        # the system, its grid, the reference block, the evaluation block and the seed
        key=lambda wc: as_key(pdtorch.config.reference_key(config, wc.system)),
        # the system's and the fine grid's code hashes
        code=lambda wc: as_key(pdtorch.config.reference_code(config, wc.system)),
        config=CONFIG,
    shell:
        "pdtorch reference --config {params.config} --system {wildcards.system}"
        " --out-table {output.table} --out-summary {output.summary}"
        " --threads {threads} > {log} 2>&1"
