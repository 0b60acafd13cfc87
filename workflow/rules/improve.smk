# Stage 2a: continuous-action improvement of the critic, per system with an improvement block
# (pdtorch improve): rounds of deriving an action at every core, adding that transition per
# core and V-iterating again from the previous round. Such a system's represent, evaluate and
# gain jobs read the improved V-function (pdtorch.plan.critic).


rule improve:
    input:
        vfunction=rules.viterate.output.vfunction,
        transitions=rules.sample.output.transitions,
    output:
        vfunction=LAYOUT.improved_vfunction("{system}"),
        summary=LAYOUT.improvement_summary("{system}"),
    log:
        LAYOUT.log("improve", "{system}"),
    benchmark:
        LAYOUT.benchmark("improve", "{system}")
    wildcard_constraints:
        system=alternation(pdtorch.plan.improved(config) or ["-"]),
    # after the V-iterations, before represent: everything downstream waits for it
    priority: PRIORITY["improve"]
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=8000,
        runtime=120,
    params:
        # the V-function's key + the resolved method and the improvement block: a method or
        # rounds change re-runs this rule and what follows, never sample or viterate
        key=lambda wc: as_key(pdtorch.config.improvement_key(config, wc.system)),
        # the system's and the improvement method's code hashes
        code=lambda wc: as_key(pdtorch.config.improvement_code(config, wc.system)),
        config=CONFIG,
    shell:
        "pdtorch improve --config {params.config} --system {wildcards.system}"
        " --vfunction {input.vfunction} --transitions {input.transitions}"
        " --out {output.vfunction} --summary {output.summary}"
        " --threads {threads} --progress > {log} 2>&1"
