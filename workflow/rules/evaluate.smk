# Stage 3: derive + closed-loop evaluation, per system (with an evaluation block) x method.


rule evaluate:
    input:
        vfunction=rules.viterate.output.vfunction,
    output:
        table=RESULTS / "{system}/eval/{method}.csv",
        trajectories=RESULTS / "{system}/eval/{method}.npz",
    params:
        # only this method's parameters and this system's evaluation settings (+ the seed of
        # the initial states): a derivation-parameter change re-runs this method's jobs only
        method=lambda wc: as_key(config["methods"][wc.method]),
        evaluation=lambda wc: as_key(config["systems"][wc.system]["evaluation"]),
        seed=config["seed"],
        config=CONFIG,
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/evaluate/{system}/{method}.log",
    benchmark:
        RESULTS / "benchmarks/evaluate/{system}/{method}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=120,
    shell:
        "pdtorch evaluate --config {params.config} --system {wildcards.system}"
        " --method {wildcards.method} --vfunction {input.vfunction}"
        " --out-table {output.table} --out-trajectories {output.trajectories}"
        " --threads {threads} --progress > {log} 2>&1"
