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
