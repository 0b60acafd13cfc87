# Stage 5: the self-contained HTML report (and its figures as PNGs for `snakemake --report`).


rule report:
    input:
        summary=RESULTS / "summary.csv",
        tests=RESULTS / "tests.csv",
        episodes=RESULTS / "episodes.csv",
        vfunctions=expand(RESULTS / "{system}/vfunction.pt", system=SYSTEMS),
        viteration=expand(RESULTS / "{system}/viteration.json", system=SYSTEMS),
        trajectories=expand(
            RESULTS / "{system}/eval/{method}.npz", system=EVAL_SYSTEMS, method=METHODS
        ),
        gym=[RESULTS / "gym_eval.csv"] if GYM else [],
    output:
        html=report(
            REPORTS / "report.html",
            caption="../report/report.rst",
            category="Report",
        ),
        figures=report(
            directory(REPORTS / "figures"),
            patterns=["{name}.png"],
            caption="../report/figures.rst",
            category="Figures",
        ),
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
