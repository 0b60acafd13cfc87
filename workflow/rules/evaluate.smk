# Stage 3: derive + closed-loop evaluation, per system (with an evaluation block) x method, on
# the multilinear V-function (eval/<method>.*) and on every other representation of the system
# (eval/<representation>/<method>.*).


rule evaluate:
    input:
        vfunction=lambda wc: critic_vfunction(wc.system),
    output:
        table=RESULTS / "{system}/eval/{method}.csv",
        trajectories=RESULTS / "{system}/eval/{method}.npz",
    params:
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
    priority: evaluation_priority(0)
    threads: 1
    resources:
        mem_mb=4000,
        runtime=120,
    shell:
        "pdtorch evaluate --config {params.config} --system {wildcards.system}"
        " --method {wildcards.method} --vfunction {input.vfunction}"
        " --out-table {output.table} --out-trajectories {output.trajectories}"
        " --threads {threads} --progress > {log} 2>&1"


rule evaluate_representation:
    input:
        vfunction=rules.represent.output.vfunction,
    output:
        table=RESULTS / "{system}/eval/{representation}/{method}.csv",
        trajectories=RESULTS / "{system}/eval/{representation}/{method}.npz",
    params:
        method=lambda wc: as_key(config["methods"][wc.method]),
        evaluation=lambda wc: as_key(config["systems"][wc.system]["evaluation"]),
        # the artifact's own key is the input's business (rule represent's params)
        seed=config["seed"],
        config=CONFIG,
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/evaluate/{system}/{representation}/{method}.log",
    benchmark:
        RESULTS / "benchmarks/evaluate/{system}/{representation}/{method}.tsv"
    priority: evaluation_priority(1)
    threads: 1
    resources:
        mem_mb=4000,
        runtime=120,
    shell:
        "pdtorch evaluate --config {params.config} --system {wildcards.system}"
        " --representation {wildcards.representation} --method {wildcards.method}"
        " --vfunction {input.vfunction}"
        " --out-table {output.table} --out-trajectories {output.trajectories}"
        " --threads {threads} --progress > {log} 2>&1"
