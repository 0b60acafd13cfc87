# Gymnasium: the derived policies in Gymnasium's own environments (Pendulum-v1,
# MountainCarContinuous-v0), an external referee; included by the Snakefile only when the
# config has a gym_eval block.

import pdtorch.gym

try:  # checked here, before any job: env ids, systems, methods with their params
    GYM_SETTINGS = pdtorch.gym.gym_eval_settings(config)
except pdtorch.config.ConfigError as exc:
    raise WorkflowError(f"invalid config: {exc}") from None
GYM_SYSTEMS = sorted({env["system"] for env in GYM_SETTINGS["envs"].values()})


rule gym_eval:
    input:
        expand(RESULTS / "{system}/vfunction.pt", system=GYM_SYSTEMS),
    output:
        table=RESULTS / "gym_eval.csv",
        episodes=RESULTS / "gym_eval_episodes.csv",
    params:
        # the resolved gym_eval block (envs, episodes, methods with parameters, seed): a
        # change there re-runs this rule only; the V-functions are inputs
        key=as_key(GYM_SETTINGS),
        config=CONFIG,
    conda:
        "../envs/pdtorch.yaml"
    log:
        RESULTS / "logs/gym_eval.log",
    benchmark:
        RESULTS / "benchmarks/gym_eval.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    shell:
        "pdtorch gym-eval --config {params.config} --vfunctions {input}"
        " --out {output.table} --out-episodes {output.episodes}"
        " --threads {threads} > {log} 2>&1"
