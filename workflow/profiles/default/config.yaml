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
# Thread tuning for a 2-core machine (the rules all say one thread). A V-iteration runs with
# two: 1.7x faster on the 3-D mountain car's 275,625 cores (25 s against 42 s); the same bits
# either way (each CSR row is summed by one thread). pdtorch.plan.PRIORITY makes the
# V-iterations run first, back to back, while nothing else is ready.
set-threads:
  viterate: 2
