# Gymnasium: the derived policies in Gymnasium's own environments (Pendulum-v1,
# MountainCarContinuous-v0), an external referee; included by the Snakefile only when the
# config has a gym_eval block. Nothing here imports gymnasium or pdtorch.gym (a second of
# imports on every parse): the config is validated (env ids included, from the light catalog
# pdtorch.gym.catalog) and its gym_eval block defaulted by pdtorch.config.validate.

GYM_KEY = pdtorch.config.gym_eval_key(config)
GYM_SYSTEMS = sorted({env["system"] for env in GYM_KEY["envs"].values()})


rule gym_eval:
    input:
        vfunctions=expand(rules.viterate.output.vfunction, system=GYM_SYSTEMS),
    output:
        table=RESULTS / "gym_eval.csv",
        episodes=RESULTS / "gym_eval_episodes.csv",
    params:
        # the resolved gym_eval block (envs, episodes, methods with parameters, seed): a
        # change there re-runs this rule only; the V-functions are inputs
        key=as_key(GYM_KEY),
        config=CONFIG,
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/gym_eval.log",
    benchmark:
        RESULTS / "benchmarks/gym_eval.tsv"
    # one long job: started with the first evaluations, not left to trail the run
    priority: 3
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    shell:
        "pdtorch gym-eval --config {params.config} --vfunctions {input.vfunctions}"
        " --out {output.table} --out-episodes {output.episodes}"
        " --threads {threads} > {log} 2>&1"
