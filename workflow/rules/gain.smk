# Stage 3b: local optimality against the LQR at the goal, per system with an LQR anchor x
# representation: every method's fitted local gain on a seeded ball around the goal, and V̂
# there against the LQR cost-to-go (pdtorch gain). Systems without an anchor are skipped; the
# report says why.


rule gain:
    input:
        vfunction=lambda wc: (
            critic_vfunction(wc.system)
            if wc.vfunction == "multilinear"
            else RESULTS / wc.system / f"vfunction.{wc.vfunction}.pt"
        ),
    output:
        table=RESULTS / "{system}/gain/{vfunction}.csv",
    params:
        # the gain block, the methods on this representation, seed and bootstrap settings; the
        # V-function's own key is the input's business
        key=lambda wc: as_key(pdtorch.gain.gain_key(config, wc.system, wc.vfunction)),
        config=CONFIG,
    wildcard_constraints:
        vfunction=alternation(["multilinear", *REPRESENTATIONS]),
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/gain/{system}/{vfunction}.log",
    benchmark:
        RESULTS / "benchmarks/gain/{system}/{vfunction}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    shell:
        "pdtorch gain --config {params.config} --system {wildcards.system}"
        " --representation {wildcards.vfunction} --vfunction {input.vfunction}"
        " --out {output.table} --threads {threads} > {log} 2>&1"
