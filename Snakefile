"""pdtorch: the reproduction pipeline.

The stages, their artifacts and the pipeline's diagram are in docs/running.md (the
documentation site: `mkdocs serve`).

`snakemake --cores 2` is the full reproduction (workflow/config/default.yaml);
`snakemake --cores 2 --configfile workflow/config/quick.yaml` the small one.
Every rule calls the `pdtorch` command line; the library never imports Snakemake.
"""

import os

from snakemake.utils import min_version

min_version("9.0")  # the update flag: a failed job keeps its last good outputs


# A --configfile *replaces* default.yaml (quick.yaml must not inherit default's systems,
# methods or blocks); --config key=value overrides apply on top of whichever file is used.
if not workflow.overwrite_configfiles:

    # beside this Snakefile, also when it runs in another directory (--directory, or a module)
    configfile: os.path.join(str(workflow.current_basedir), "workflow/config/default.yaml")


# Helpers, and the config validated by pdtorch.config.validate (the one owner: the same
# check and defaults as every `pdtorch` command), before any rule is defined.
include: "workflow/rules/common.smk"


# What runs and where it lands: pdtorch.plan is the one owner (nothing is computed here).
LAYOUT = pdtorch.plan.Layout.of(config)
CONFIG = LAYOUT.config()
SYSTEMS = pdtorch.plan.systems(config)
METHODS = list(config["methods"])
EVALUATIONS = pdtorch.plan.evaluations(config)
REPRESENTED = pdtorch.plan.represented(config)
GAINS = pdtorch.plan.gains(config)
GYM = pdtorch.plan.has_gym(config)
REFERENCED = pdtorch.plan.referenced(config)
# the code hashes of every class the evaluations use (pdtorch.identity; the stats tables' and
# the report's rerun trigger)
RUN_CODE = pdtorch.config.run_code(config, EVALUATIONS)
PRIORITY = pdtorch.plan.PRIORITY
viterate_threads = pdtorch.plan.viterate_threads


onstart:
    # only when jobs are about to run: a dry run, --lint or --report writes nothing
    on_start(CONFIG)


onsuccess:
    # a job's log is not shown on success: say it here, where the user looks
    warn_unconverged()
    pdtorch.archive.record_run(LAYOUT.results, "finish")


onerror:
    # each failed job's error where the user looks, and its kept outputs marked out of date
    on_error()


wildcard_constraints:
    system=alternation(SYSTEMS),
    method=alternation(METHODS),
    representation=alternation(sorted({r for _, r in REPRESENTED})),


include: "workflow/rules/sample.smk"
include: "workflow/rules/viterate.smk"
include: "workflow/rules/improve.smk"
include: "workflow/rules/represent.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/gain.smk"
include: "workflow/rules/stats.smk"


# The reference optimum and regret (pdtorch.reference, pdtorch.regret): only for the systems
# with a reference block.
if REFERENCED:

    include: "workflow/rules/reference.smk"
    include: "workflow/rules/regret.smk"


# Gymnasium hook: rule gym_eval -> results/<run>/gym_eval.csv; rule all and the report take
# it only when the config has a gym_eval block.
if GYM:

    include: "workflow/rules/gym.smk"


include: "workflow/rules/report.smk"


rule all:
    default_target: True
    input:
        [LAYOUT.vfunction(s) for s in SYSTEMS],
        rules.stats.output.summary,
        rules.stats.output.tests,
        rules.gym_eval.output.table if GYM else [],
        rules.regret.output.summary if REFERENCED else [],
        rules.report.output.html,
        rules.report.output.figures,
