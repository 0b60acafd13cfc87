# SLURM cluster: needs the optional extra `pip install -e ".[slurm]"`
# (snakemake-executor-plugin-slurm), then
#   snakemake --workflow-profile workflow/profiles/slurm
# Set your account/partition below (or via --default-resources on the command line).
executor: slurm
jobs: 50
latency-wait: 60
retries: 1
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true

default-resources:
  slurm_account: ""          # e.g. "myproject"; empty: the cluster's default
  slurm_partition: ""        # e.g. "cpu"
  mem_mb: 4000
  runtime: 60                # minutes
  cpus_per_task: 1

# Per-rule threads and resources for the full reproduction (workflow/config/default.yaml),
# one entry for every rule (pdtorch.plan.RULES); the rules' own `resources:` are the fallback.
# V-iteration of the 4-D systems dominates.
set-threads:
  sample: 4
  viterate: 8
  improve: 1
  represent: 1
  reference: 1
  evaluate: 2
  gain: 1
  gym_eval: 2
  stats: 1
  regret: 1
  report: 1
set-resources:
  sample:
    mem_mb: 8000
    runtime: 60
    cpus_per_task: 4
  viterate:
    mem_mb: 16000
    runtime: 240
    cpus_per_task: 8
  improve:
    mem_mb: 8000
    runtime: 120
    cpus_per_task: 1
  represent:
    mem_mb: 4000
    runtime: 60
    cpus_per_task: 1
  reference:
    mem_mb: 4000
    runtime: 60
    cpus_per_task: 1
  evaluate:
    mem_mb: 4000
    runtime: 180
    cpus_per_task: 2
  gain:
    mem_mb: 2000
    runtime: 30
    cpus_per_task: 1
  gym_eval:
    mem_mb: 4000
    runtime: 120
    cpus_per_task: 2
  stats:
    mem_mb: 2000
    runtime: 30
    cpus_per_task: 1
  regret:
    mem_mb: 2000
    runtime: 30
    cpus_per_task: 1
  report:
    mem_mb: 4000
    runtime: 30
    cpus_per_task: 1
