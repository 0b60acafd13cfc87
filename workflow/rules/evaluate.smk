# Stage 3: derive + closed-loop evaluation, per system (with an evaluation block) x
# representation x method. The wildcard `evaluation` is pdtorch.plan.evaluation_name: the
# method on the default representation (eval/<method>.*, the paper's paths), and
# <representation>/<method> on the others (eval/<representation>/<method>.*).


rule evaluate:
    input:
        # the artifact's own key is the input's business (rule viterate's, improve's or
        # represent's params)
        vfunction=lambda wc: pdtorch.plan.critic(config, LAYOUT, wc.system, evaluation_part(0)(wc)),
    output:
        # keep_last_good: a failing job leaves the last good table (common.smk)
        table=keep_last_good(LAYOUT.evaluation_dir("{system}") / "{evaluation}.csv"),
        # the code record of the classes that made the table (pdtorch.identity.sidecar)
        code=keep_last_good(LAYOUT.evaluation_dir("{system}") / "{evaluation}.code.json"),
        trajectories=keep_last_good(LAYOUT.evaluation_dir("{system}") / "{evaluation}.npz"),
    log:
        LAYOUT.log("evaluate", "{system}", "{evaluation}"),
    benchmark:
        LAYOUT.benchmark("evaluate", "{system}", "{evaluation}")
    wildcard_constraints:
        evaluation=alternation(
            sorted({pdtorch.plan.evaluation_name(r, m) for _, r, m in EVALUATIONS})
        ),
    priority: evaluation_priority
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        representation=evaluation_part(0),
        method=evaluation_part(1),
        # the methods block's entry with the system's method_params on top
        method_key=lambda wc: as_key(
            pdtorch.config.method_entry(config, wc.system, evaluation_part(1)(wc))
        ),
        evaluation=lambda wc: as_key(config["systems"][wc.system]["evaluation"]),
        # the code hashes of the V-function's classes and the method's: a method edit
        # re-runs that method's evaluations only
        code=lambda wc: as_key(
            pdtorch.config.evaluation_code(
                config, wc.system, evaluation_part(0)(wc), evaluation_part(1)(wc)
            )
        ),
        seed=config["seed"],
        config=CONFIG,
    shell:
        "pdtorch evaluate --config {params.config} --system {wildcards.system}"
        " --representation {params.representation} --method {params.method}"
        " --vfunction {input.vfunction}"
        " --out-table {output.table} --out-trajectories {output.trajectories}"
        " --threads {threads} --progress > {log} 2>&1"
