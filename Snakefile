"""pdtorch: the reproduction pipeline.

    config -> sample (per system) -> viterate (per system) [-> improve (per system with an
           improvement block)] -> represent (system x representation)
           -> evaluate (system x representation x method)
           -> gain (system with an LQR anchor x representation)
           -> stats (per run) -> report (reports/<run>/report.html)

`snakemake --cores 2` is the full reproduction (workflow/config/default.yaml);
`snakemake --cores 2 --configfile workflow/config/quick.yaml` the small one.
Every rule calls the `pdtorch` command line; the library never imports Snakemake.
"""

from snakemake.utils import min_version

min_version("8.0")


# A --configfile *replaces* default.yaml (quick.yaml must not inherit default's systems,
# methods or blocks); --config key=value overrides apply on top of whichever file is used.
if not workflow.overwrite_configfiles:

    configfile: "workflow/config/default.yaml"


# Helpers, and the config validated by pdtorch.config.validate (the one owner: the same
# check and defaults as every `pdtorch` command), before any rule is defined.
include: "workflow/rules/common.smk"


RUN = config["run"]
RESULTS = Path("results") / RUN
REPORTS = Path("reports") / RUN
CONFIG = RESULTS / "config.yaml"
SYSTEMS = list(config["systems"])
EVAL_SYSTEMS = [s for s in SYSTEMS if config["systems"][s].get("evaluation")]
METHODS = list(config["methods"])
# (system, representation, method) of every evaluate job; multilinear is the V-iteration
# artifact itself and keeps the paper's paths (eval/<method>.csv)
EVALUATIONS = [
    (s, r, m)
    for s in EVAL_SYSTEMS
    for r in config["systems"][s]["representations"]
    for m in pdtorch.config.representation_methods(config, s, r)
]
REPRESENTATIONS = sorted({r for _, r, _ in EVALUATIONS} - {"multilinear"})
# (system, representation) of every gain job: evaluated systems with an LQR anchor at the goal
import pdtorch.gain  # noqa: E402

GAINS = [
    (s, r)
    for s in pdtorch.gain.gain_systems(config)
    for r in config["systems"][s]["representations"]
]
GYM = bool(config.get("gym_eval"))


onstart:
    # only when jobs are about to run: a dry run, --lint or --report writes nothing
    on_start(CONFIG)


onsuccess:
    # a job's log is not shown on success: say it here, where the user looks
    warn_unconverged(RESULTS, SYSTEMS)


wildcard_constraints:
    system=alternation(SYSTEMS),
    method=alternation(METHODS),
    representation=alternation(REPRESENTATIONS),


include: "workflow/rules/sample.smk"
include: "workflow/rules/viterate.smk"
include: "workflow/rules/improve.smk"
include: "workflow/rules/represent.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/gain.smk"
include: "workflow/rules/stats.smk"
# Gymnasium hook: rule gym_eval -> results/<run>/gym_eval.csv; rule all and the report take
# it only when the config has a gym_eval block.
if GYM:

    include: "workflow/rules/gym.smk"


include: "workflow/rules/report.smk"


rule all:
    default_target: True
    input:
        expand(rules.viterate.output.vfunction, system=SYSTEMS),
        rules.stats.output.summary,
        rules.stats.output.tests,
        rules.gym_eval.output.table if GYM else [],
        rules.report.output.html,
