# Local runs: `snakemake --workflow-profile workflow/profiles/default` (2 cores, print the
# shell commands, show the log of a failed job, re-run jobs a killed run left incomplete).
cores: 2
printshellcmds: true
keep-going: false
rerun-incomplete: true
show-failed-logs: true
latency-wait: 5
# rerun-triggers: the default set (mtime, params, input, software-env, code); params is what
# makes a derivation-parameter change re-run only that method's evaluation and what follows.
# Threads: viterate runs two on a grid of at least pdtorch.plan.TWO_THREAD_CORES cores and
# one otherwise (the plan decides it, since Snakemake finds this profile only when asked
# for it); `set-threads:` here would override it for every grid.
