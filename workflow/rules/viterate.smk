# Stage 2: fuzzy V-iteration to ||dV||_inf <= epsilon, per system.


rule viterate:
    input:
        transitions=rules.sample.output.transitions,
    output:
        vfunction=RESULTS / "{system}/vfunction.pt",
        summary=RESULTS / "{system}/viteration.json",
    params:
        # sampling key + the viteration block (epsilon, max_iterations)
        key=lambda wc: as_key(pdtorch.config.viteration_key(config, wc.system)),
        config=CONFIG,
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/viterate/{system}.log",
    benchmark:
        RESULTS / "benchmarks/viterate/{system}.tsv"
    # as sample: first, so that the one-thread jobs fill both cores to the end
    priority: 3
    threads: 2
    resources:
        mem_mb=8000,
        runtime=120,
    shell:
        "pdtorch viterate --config {params.config} --system {wildcards.system}"
        " --transitions {input.transitions} --out {output.vfunction} --summary {output.summary}"
        " --threads {threads} --progress > {log} 2>&1"
