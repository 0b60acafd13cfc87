# Stage 3b: local optimality against the LQR at the goal, per system with an LQR anchor x
# representation: every method's fitted local gain on a seeded ball around the goal, and V̂
# there against the LQR cost-to-go (pdtorch gain). Systems without an anchor are skipped; the
# report says why.


rule gain:
    input:
        vfunction=lambda wc: pdtorch.plan.critic(config, LAYOUT, wc.system, wc.vfunction),
    output:
        table=keep_last_good(LAYOUT.gain("{system}", "{vfunction}")),
        code=keep_last_good(code_sidecar(LAYOUT.gain("{system}", "{vfunction}"))),
    log:
        LAYOUT.log("gain", "{system}", "{vfunction}"),
    benchmark:
        LAYOUT.benchmark("gain", "{system}", "{vfunction}")
    wildcard_constraints:
        vfunction=alternation(sorted({r for _, r in GAINS})),
    priority: PRIORITY["gain"]
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        # the gain block, the methods on this representation, seed and bootstrap settings; the
        # V-function's own key is the input's business
        key=lambda wc: as_key(pdtorch.config.gain_key(config, wc.system, wc.vfunction)),
        code=lambda wc: as_key(pdtorch.config.gain_code(config, wc.system, wc.vfunction)),
        config=CONFIG,
    shell:
        "pdtorch gain --config {params.config} --system {wildcards.system}"
        " --representation {wildcards.vfunction} --vfunction {input.vfunction}"
        " --out {output.table} --threads {threads} > {log} 2>&1"
