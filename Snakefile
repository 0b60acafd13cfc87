"""pdtorch: the reproduction pipeline.

    config -> sample (per system) -> viterate (per system) -> evaluate (system x method)
           -> stats (per run) -> report (reports/<run>/report.html)

`snakemake --cores 2` is the full reproduction (workflow/config/default.yaml);
`snakemake --cores 2 --configfile workflow/config/quick.yaml` the small one.
Every rule calls the `pdtorch` command line; the library never imports Snakemake.
"""

import copy
import sys
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

min_version("8.0")


configfile: "workflow/config/default.yaml"


# A --configfile given on the command line *replaces* default.yaml instead of being merged
# into it (Snakemake's default): quick.yaml must not inherit default's extra systems,
# methods or blocks. --config key=value overrides still apply on top.
if workflow.overwrite_configfiles and not workflow.config_settings.replace_workflow_config:
    config.clear()
    config.update(copy.deepcopy(workflow.config_settings.overwrite_config))


include: "workflow/rules/common.smk"


# Structure and types first (JSON Schema, fills the defaults), then what only the library
# knows (system and method names and parameters): a bad config stops here, before any job.
try:
    validate(config, "workflow/schemas/config.schema.yaml")
except WorkflowError as exc:
    from jsonschema.exceptions import ValidationError

    cause = exc.__context__ if isinstance(exc.__context__, ValidationError) else None
    raise WorkflowError(f"invalid config: {_explain(cause) if cause else exc}") from None

# The rules run the `pdtorch` of the environment Snakemake runs in, activated or not.
use_this_environment()
sys.path.insert(0, workflow.basedir)  # import pdtorch from this checkout even if not installed
import pdtorch.config  # noqa: E402

try:
    pdtorch.config.check(config)
except pdtorch.config.ConfigError as exc:
    raise WorkflowError(f"invalid config: {exc}") from None


RUN = config["run"]
RESULTS = Path("results") / RUN
REPORTS = Path("reports") / RUN
SYSTEMS = list(config["systems"])
EVAL_SYSTEMS = [s for s in SYSTEMS if config["systems"][s].get("evaluation")]
METHODS = list(config["methods"])
GYM = bool(config.get("gym_eval"))


CONFIG = RESULTS / "config.yaml"


onstart:
    # only when jobs are about to run: a dry run, --lint or --report writes nothing
    write_effective_config(CONFIG)


onsuccess:
    # a job's log is not shown on success: say it here, where the user looks
    warn_unconverged(RESULTS, SYSTEMS)


wildcard_constraints:
    system=alternation(SYSTEMS),
    method=alternation(METHODS),


include: "workflow/rules/sample.smk"
include: "workflow/rules/viterate.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/stats.smk"
# Gymnasium hook: workflow/rules/gym.smk defines rule gym_eval -> results/<run>/gym_eval.csv;
# rule all and the report take it only when the config has a gym_eval block.
if GYM:

    include: "workflow/rules/gym.smk"


include: "workflow/rules/report.smk"


rule all:
    default_target: True
    input:
        expand(RESULTS / "{system}/vfunction.pt", system=SYSTEMS),
        RESULTS / "summary.csv",
        RESULTS / "tests.csv",
        [RESULTS / "gym_eval.csv"] if GYM else [],
        REPORTS / "report.html",
