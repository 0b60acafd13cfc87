# Stage 2b: V-function representations other than the default (the V-iteration artifact
# itself), per system x representation of systems.<system>.representations.


rule represent:
    input:
        vfunction=lambda wc: pdtorch.plan.critic(config, LAYOUT, wc.system),
    output:
        vfunction=keep_last_good(LAYOUT.vfunction("{system}", "{representation}")),
    log:
        LAYOUT.log("represent", "{system}", "{representation}"),
    benchmark:
        LAYOUT.benchmark("represent", "{system}", "{representation}")
    # its evaluations are the run's longest jobs (PCHIP and B-spline V-functions are dearer to
    # evaluate): started early, they overlap the rest instead of trailing the run. One thread
    # (a 1-2 s job): with two it waited for both cores to be free, which 1-thread jobs never
    # leave, and its evaluations trailed the run
    priority: PRIORITY["represent"]
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    params:
        # the V-function's key + this representation's parameters: a change re-runs its jobs only
        key=lambda wc: as_key(
            pdtorch.config.representation_key(config, wc.system, wc.representation)
        ),
        # the critic's classes' code hashes + this representation's
        code=lambda wc: as_key(
            pdtorch.config.representation_code(config, wc.system, wc.representation)
        ),
        config=CONFIG,
    shell:
        "pdtorch represent --config {params.config} --system {wildcards.system}"
        " --representation {wildcards.representation} --vfunction {input.vfunction}"
        " --out {output.vfunction} --threads {threads} --progress > {log} 2>&1"
