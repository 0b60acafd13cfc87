# Stage 4b: regret against the reference optimum, for the systems with a reference (pdtorch
# regret): per episode, and summarised per method with its CI and the share of the discrete
# policy's regret closed. The stats tables are left as they are.


rule regret:
    input:
        tables=[LAYOUT.evaluation(s, r, m) for s, r, m in EVALUATIONS if s in REFERENCED],
        references=[LAYOUT.reference(s) for s in REFERENCED],
        summaries=[LAYOUT.reference(s, "json") for s in REFERENCED],
    output:
        episodes=keep_last_good(LAYOUT.regret()),
        summary=keep_last_good(LAYOUT.regret_summary()),
        # the code records beside the tables (pdtorch.identity.sidecar)
        codes=[keep_last_good(code_sidecar(t)) for t in (LAYOUT.regret(), LAYOUT.regret_summary())],
    log:
        LAYOUT.log("regret"),
    benchmark:
        LAYOUT.benchmark("regret")
    priority: PRIORITY["regret"]
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        seed=config["seed"],
        stats=as_key(config["stats"]),
        # the referenced systems' evaluations' and references' code hashes
        code=as_key(pdtorch.config.regret_code(config, EVALUATIONS, REFERENCED)),
        config=CONFIG,
    shell:
        "pdtorch regret --config {params.config} --tables {input.tables}"
        " --references {input.references} --out-episodes {output.episodes}"
        " --out-summary {output.summary} --threads {threads} > {log} 2>&1"
