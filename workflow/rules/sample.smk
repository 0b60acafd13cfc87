# Stage 1: transitions on the fuzzy grid for the discrete action set, per system.


rule sample:
    output:
        transitions=RESULTS / "{system}/transitions.pt",
    params:
        # what the transition artifact depends on (params, grid, actions): nothing else re-runs it
        key=lambda wc: as_key(pdtorch.config.sampling_key(config, wc.system)),
        config=CONFIG,
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/sample/{system}.log",
    benchmark:
        RESULTS / "benchmarks/sample/{system}.tsv"
    # the run's two-thread stages first (nothing else runs beside them), then what they feed
    priority: 3
    threads: 2
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        "pdtorch sample --config {params.config} --system {wildcards.system} --out {output.transitions}"
        " --threads {threads} --progress > {log} 2>&1"
