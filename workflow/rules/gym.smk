# Gymnasium: the derived policies in Gymnasium's own environments (Pendulum-v1,
# MountainCarContinuous-v0), an external referee; included by the Snakefile only when the
# config has a gym_eval block. Nothing here imports gymnasium or pdtorch.gym (a second of
# imports on every parse): the config is validated (env ids included, from the light catalog
# pdtorch.gym.catalog) and its gym_eval block defaulted by pdtorch.config.validate.

GYM_KEY = pdtorch.config.gym_eval_key(config)


rule gym_eval:
    input:
        vfunctions=[LAYOUT.vfunction(s) for s in pdtorch.plan.gym_systems(config)],
    output:
        table=keep_last_good(LAYOUT.gym_table()),
        code=keep_last_good(code_sidecar(LAYOUT.gym_table())),
        episodes=keep_last_good(LAYOUT.gym_episodes()),
    log:
        LAYOUT.log("gym_eval"),
    benchmark:
        LAYOUT.benchmark("gym_eval")
    # one long job: started with the first evaluations, not left to trail the run
    priority: PRIORITY["gym_eval"]
    conda:
        "../envs/pdtorch.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    params:
        # the resolved gym_eval block (envs, episodes, methods with parameters, seed): a
        # change there re-runs this rule only; the V-functions are inputs
        key=as_key(GYM_KEY),
        # the code hashes of its systems' and methods' classes
        code=as_key(pdtorch.config.gym_code(config)),
        config=CONFIG,
    shell:
        "pdtorch gym-eval --config {params.config} --vfunctions {input.vfunctions}"
        " --out {output.table} --out-episodes {output.episodes}"
        " --threads {threads} > {log} 2>&1"
