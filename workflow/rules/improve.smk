# Stage 2a: continuous-action improvement of the critic, per system with an improvement block
# (pdtorch improve): rounds of deriving an action at every core, adding that transition per
# core and V-iterating again from the previous round. Such a system's representations,
# evaluations and gains use the improved V-function (critic_vfunction).

IMPROVED = [s for s in SYSTEMS if pdtorch.config.improvement_block(config, s) is not None]


def critic_vfunction(system: str) -> Path:
    """The V-function that feeds ``system``'s representations, evaluations and gains."""
    if system in IMPROVED:
        return RESULTS / system / "vfunction.improved.pt"
    return RESULTS / system / "vfunction.pt"


rule improve:
    input:
        vfunction=rules.viterate.output.vfunction,
        transitions=rules.sample.output.transitions,
    output:
        vfunction=RESULTS / "{system}/vfunction.improved.pt",
        summary=RESULTS / "{system}/improvement.json",
    params:
        # the V-function's key + the resolved method and the improvement block: a method or
        # rounds change re-runs this rule and what follows, never sample or viterate
        key=lambda wc: as_key(pdtorch.config.improvement_key(config, wc.system)),
        config=CONFIG,
    wildcard_constraints:
        system=alternation(IMPROVED or ["-"]),
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/improve/{system}.log",
    benchmark:
        RESULTS / "benchmarks/improve/{system}.tsv"
    # after the V-iterations (priority 10), before represent (3): everything downstream waits
    priority: 5
    threads: 1
    resources:
        mem_mb=8000,
        runtime=120,
    shell:
        "pdtorch improve --config {params.config} --system {wildcards.system}"
        " --vfunction {input.vfunction} --transitions {input.transitions}"
        " --out {output.vfunction} --summary {output.summary}"
        " --threads {threads} --progress > {log} 2>&1"
