# Stage 5: the self-contained HTML report (and its figures as PNGs for `snakemake --report`).


rule report:
    input:
        summary=rules.stats.output.summary,
        tests=rules.stats.output.tests,
        episodes=rules.stats.output.episodes,
        vfunctions=[pdtorch.plan.critic(config, LAYOUT, s) for s in SYSTEMS],
        viteration=[LAYOUT.viteration_summary(s) for s in SYSTEMS],
        trajectories=evaluation_outputs("npz"),
        gains=gain_outputs(),
        gym=rules.gym_eval.output.table if GYM else [],
        regret=rules.regret.output.summary if REFERENCED else [],
    output:
        # keep_last_good (common.smk): a failing report leaves the last good one and its figures
        html=in_report(keep_last_good(LAYOUT.report()), "report"),
        figures=in_report(
            keep_last_good(directory(LAYOUT.figures())), "figures", patterns=["{name}.png"]
        ),
    log:
        LAYOUT.log("report"),
    benchmark:
        LAYOUT.benchmark("report")
    priority: PRIORITY["report"]
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    params:
        # the report shows the whole config (provenance), so any config change re-renders it
        config_key=as_key(config),
        # and the code hashes of every class the run used (its provenance section)
        code=as_key(RUN_CODE),
        config=CONFIG,
        results=LAYOUT.results,
    shell:
        "pdtorch report --config {params.config} --results {params.results}"
        " --out {output.html} --figures {output.figures} --threads {threads} > {log} 2>&1"
