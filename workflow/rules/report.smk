# Stage 5: the self-contained HTML report (and its figures as PNGs for `snakemake --report`).


rule report:
    input:
        summary=rules.stats.output.summary,
        tests=rules.stats.output.tests,
        episodes=rules.stats.output.episodes,
        vfunctions=expand(rules.viterate.output.vfunction, system=SYSTEMS),
        viteration=expand(rules.viterate.output.summary, system=SYSTEMS),
        trajectories=evaluation_outputs("npz"),
        gains=gain_outputs(),
        gym=rules.gym_eval.output.table if GYM else [],
    output:
        html=in_report(REPORTS / "report.html", "report"),
        figures=in_report(directory(REPORTS / "figures"), "figures", patterns=["{name}.png"]),
    params:
        # the report shows the whole config (provenance), so any config change re-renders it
        config_key=as_key(config),
        config=CONFIG,
        results=RESULTS,
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/report.log",
    benchmark:
        RESULTS / "benchmarks/report.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        "pdtorch report --config {params.config} --results {params.results}"
        " --out {output.html} --figures {output.figures} --threads {threads} > {log} 2>&1"
