"""A bad config gives one line naming the key, the same from Snakemake and every command.

Snakemake stops before any job starts; each `pdtorch` command stops with exit status 2
before it reads an input. User errors (config, artifacts, input files) are one line; a bug
keeps its traceback, and ``-v`` shows one always.
"""

from __future__ import annotations

import copy
import logging
import re
import shutil
import subprocess

import pytest
import yaml
from conftest import QUICK, ROOT, snakemake, snakemake_command, snakemake_env

from pdtorch import cli
from pdtorch import config as cfg


def _edit(c: dict, path: list, value) -> None:
    for key in path[:-1]:
        c = c[key]
    c[path[-1]] = value


CASES = {
    # kind: (edit of quick.yaml, words the message must contain)
    "unknown key": (
        lambda c: _edit(c, ["systems", "pendulum", "viteration", "tolerance"], 1e-3),
        ["systems.pendulum.viteration.tolerance", "epsilon"],
    ),
    "unknown top-level key": (lambda c: _edit(c, ["method"], {}), ["method", "methods"]),
    "wrong type": (
        lambda c: _edit(c, ["systems", "pendulum", "evaluation", "horizon"], "long"),
        ["systems.pendulum.evaluation.horizon", "integer"],
    ),
    "out of range count": (
        lambda c: _edit(c, ["systems", "pendulum", "grid", 0, "count"], 1),
        ["systems.pendulum.grid[0].count", "minimum of 2"],
    ),
    "out of range epsilon": (
        lambda c: _edit(c, ["systems", "pendulum", "viteration", "epsilon"], 0.0),
        ["systems.pendulum.viteration.epsilon"],
    ),
    "out of range gamma": (
        lambda c: _edit(c, ["systems", "pendulum", "params", "gamma"], 1.0),
        ["systems.pendulum.params.gamma", "maximum of 1"],
    ),
    "unknown system": (
        lambda c: _edit(c, ["systems", "cartpole"], copy.deepcopy(c["systems"]["pendulum"])),
        ["systems.cartpole", "unknown system", "pendulum"],
    ),
    "unknown method": (
        lambda c: _edit(c, ["methods", "newton"], {}),
        ["methods.newton", "unknown derivation method", "fine_grid"],
    ),
    "unknown method parameter": (
        lambda c: _edit(c, ["methods", "fine_grid"], {"pts": 3}),
        ["methods.fine_grid", "pts", "points"],
    ),
    "method parameter type (from the dataclass)": (
        lambda c: _edit(c, ["methods", "chebyshev"], {"degree": "high"}),
        ["methods.chebyshev.degree", "an integer or a non-empty list of integers", "'high'"],
    ),
    "method parameter value (from the dataclass)": (
        lambda c: _edit(c, ["methods", "cem"], {"population": 1}),
        ["methods.cem", "population must be at least 2"],
    ),
    "gym_eval system missing": (
        lambda c: _edit(c, ["gym_eval", "envs", "Pendulum-v1", "system"], "nowhere"),
        ["gym_eval.envs.Pendulum-v1.system", "'nowhere'"],
    ),
}


def _write_case(kind: str, tmp_path):
    edit, words = CASES[kind]
    config = yaml.safe_load(QUICK.read_text())
    edit(config)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    return path, words


def _message(text: str) -> str:
    """The one ``invalid config: ...`` line of an output (exactly one must be there)."""
    lines = re.findall(r"invalid config: .*", text)
    assert len(set(lines)) == 1, text[-3000:]
    return lines[0]


def _cli(argv: list[str], caplog) -> tuple[int, str]:
    caplog.clear()
    with caplog.at_level(logging.ERROR, logger="pdtorch"):
        code = cli.main(argv)
    return code, caplog.text


def every_command(config, tmp_path) -> dict[str, list[str]]:
    """Each `pdtorch` command with ``config`` and inputs it never reaches (config comes first)."""
    t, c = str(tmp_path / "absent"), str(config)
    return {
        "check": ["check", "--config", c],
        "sample": ["sample", "--config", c, "--system", "pendulum", "--out", t],
        "viterate": ["viterate", "--config", c, "--system", "pendulum", "--transitions", t]
        + ["--out", t],
        "evaluate": ["evaluate", "--config", c, "--system", "pendulum", "--method", "discrete"]
        + ["--vfunction", t, "--out-table", t, "--out-trajectories", t],
        "stats": ["stats", "--config", c, "--tables", t, "--out-episodes", t]
        + ["--out-summary", t, "--out-tests", t],
        "report": ["report", "--config", c, "--results", t, "--out", t, "--figures", t],
        "gym-eval": ["gym-eval", "--config", c, "--vfunctions", t, "--out", t],
    }


@pytest.mark.parametrize("kind", list(CASES))
def test_every_command_gives_one_line_naming_the_key(kind, tmp_path, caplog):
    path, words = _write_case(kind, tmp_path)
    with pytest.raises(cfg.ConfigError):
        cfg.load(path)
    messages = set()
    for name, argv in every_command(path, tmp_path).items():
        code, text = _cli(argv, caplog)
        assert code == 2, name
        assert "Traceback" not in text and len(text.strip().splitlines()) == 1, text
        messages.add(_message(text))
    assert len(messages) == 1, messages  # the same line from every command
    (line,) = messages
    for word in words:
        assert word in line, word
    assert not list(tmp_path.glob("absent*")), "a command wrote an output"


@pytest.mark.slow  # a Snakemake start-up each (~3-6 s)
@pytest.mark.parametrize("kind", list(CASES))
def test_snakemake_gives_the_same_line_and_starts_no_job(kind, tmp_path, caplog):
    path, words = _write_case(kind, tmp_path)
    workdir = tmp_path / "work"
    workdir.mkdir()
    proc = snakemake(workdir, "--cores", "1", configfile=path, check=False)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 2
    line = _message(text)
    # the message is all Snakemake prints: no "WorkflowError in file ...", no frames after it
    assert proc.stderr.splitlines() == [line] and not proc.stdout.strip(), text
    for word in words:
        assert word in line, f"{kind}: {word!r} not in:\n{text[-2000:]}"
    assert not (workdir / "results").exists(), "a job (or the run) started"
    assert "Building DAG" not in text and "localrule" not in text
    code, cli_text = _cli(every_command(path, tmp_path)["sample"], caplog)
    assert code == 2 and _message(cli_text) == line  # the same one line from the CLI


@pytest.mark.slow
def test_good_config_passes(tmp_path):
    """The control: quick.yaml itself is accepted (a dry run plans jobs)."""
    proc = snakemake(tmp_path, "-n", "--cores", "1")
    assert "sample" in proc.stdout


# ------------------------------------------------- defaults and method parameters
def test_load_fills_every_default_the_commands_read(tmp_path):
    """A minimal config gets the schema's defaults, so no command re-codes one."""
    quick = yaml.safe_load(QUICK.read_text())
    minimal = {
        "run": "m",
        "systems": {
            "pendulum": {"grid": quick["systems"]["pendulum"]["grid"], "evaluation": {}},
            "gym_pendulum": {"grid": quick["systems"]["gym_pendulum"]["grid"]},
        },
        "methods": {"discrete": None},
        "gym_eval": {"envs": {"Pendulum-v1": {"system": "gym_pendulum"}}},
    }
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(minimal))
    config = cfg.load(path)
    assert config["seed"] == 0
    assert config["stats"] == {
        "resamples": 9999,
        "confidence": 0.95,
        "equivalence_margin": 0.01,
        "floors": {"avg_reward": 1e-4, "ss_error": 0.01, "chattering": 1e-3},
    }
    sc = config["systems"]["pendulum"]
    assert sc["params"] == {} and sc["actions"] is None
    assert sc["viteration"] == {
        "epsilon": 1e-6,
        "max_iterations": 10000,
        "algorithm": "plain",
        "evaluation_sweeps": 40,
        "layout": "csr",
        "require_convergence": False,
    }
    assert sc["evaluation"] == {
        "horizon": 200,
        "initial_states": 100,
        "trajectories": 3,
        "objective": "fused",
    }
    assert config["gym_eval"] == {
        "envs": {"Pendulum-v1": {"system": "gym_pendulum", "episodes": 100}},
        "methods": ["discrete", "fine_grid"],
        "batch": 1000,
        "seed": 0,
    }
    assert cfg.validate(config) == config  # idempotent: the effective config validates as is
    assert minimal["systems"]["pendulum"].get("viteration") is None  # the input is not changed


def test_a_config_can_set_everything_a_method_class_accepts():
    """Per-dimension Chebyshev degrees (a list) pass and reach the method as the class has them."""
    from pdtorch import derivation
    from pdtorch.config import build_method

    config = yaml.safe_load(QUICK.read_text())
    config["methods"]["chebyshev"] = {"degree": [4, 6], "autograd": True, "grid": 0}
    with pytest.raises(
        cfg.ConfigError,
        match=r"methods.chebyshev: degree \[4, 6\] has 2 .*"
        r"the action space has 1 dimensions \(system pendulum\)",
    ):
        cfg.validate(config)  # the pendulum has one action dimension
    for name in ("pendulum", "gym_pendulum", "gym_mountain_car"):  # keep the 2-D systems
        del config["systems"][name]
    del config["gym_eval"]
    config = cfg.validate(config)
    method = build_method(config, "chebyshev")
    assert method == derivation.make("chebyshev", degree=(4, 6), autograd=True, grid=0)
    assert method.degree == (4, 6)
    # every field of every method can be set: each class's defaults, given explicitly, pass
    import dataclasses

    for name, cls in derivation.REGISTRY.items():
        params = {f.name: f.default for f in dataclasses.fields(cls)}
        params = {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()}
        config["methods"][name] = params
    cfg.validate(config)


# ----------------------------------------------------------- user errors, bugs
def test_yaml_syntax_error_names_file_and_line(tmp_path, caplog):
    path = tmp_path / "broken.yaml"
    path.write_text("run: quick\nsystems:\n  pendulum: {grid: [\n  bad\n")
    code, text = _cli(every_command(path, tmp_path)["sample"], caplog)
    assert code == 2 and "Traceback" not in text and len(text.strip().splitlines()) == 1
    assert f"invalid config: {path}:5:1: YAML syntax error" in text


def test_config_that_is_a_directory_or_missing(tmp_path, caplog):
    code, text = _cli(every_command(tmp_path, tmp_path)["sample"], caplog)
    assert code == 2 and f"invalid config: config file {tmp_path} is not a file" in text
    code, text = _cli(every_command(tmp_path / "nope.yaml", tmp_path)["sample"], caplog)
    assert code == 2 and "does not exist" in text and "Traceback" not in text


def test_unknown_system_has_one_prefix(tmp_path, caplog):
    argv = every_command(QUICK, tmp_path)["sample"]
    argv[argv.index("pendulum")] = "nosuch"
    code, text = _cli(argv, caplog)
    assert code == 2
    assert "invalid config: systems.nosuch: not in this config; it has: " in text
    assert text.count("systems.nosuch") == 1, text


def test_missing_stats_table_is_one_line(tmp_path, caplog):
    code, text = _cli(every_command(QUICK, tmp_path)["stats"], caplog)
    assert code == 2 and "Traceback" not in text and len(text.strip().splitlines()) == 1
    assert f"episode table {tmp_path / 'absent'} does not exist; rule evaluate" in text


def test_out_in_a_missing_directory_is_created(tmp_path, caplog):
    """``--out`` in a directory that does not exist yet: the command makes it (every writer)."""
    out = tmp_path / "new" / "deeper" / "t.pt"
    argv = ["sample", "--config", str(QUICK), "--system", "pendulum", "--out", str(out)]
    assert cli.main([*argv, "--threads", "1"]) == 0 and out.exists()
    # an --out that cannot be made (a file where a directory is needed): one line
    blocker = tmp_path / "file"
    blocker.write_text("")
    argv[-1] = str(blocker / "t.pt")
    code, text = _cli([*argv, "--threads", "1"], caplog)
    assert code == 2 and "Traceback" not in text and str(blocker) in text


def test_a_bug_keeps_its_traceback_and_v_shows_one_for_user_errors(tmp_path, caplog, monkeypatch):
    def broken(path):
        raise ValueError("a bug, not the user's fault")

    monkeypatch.setattr(cfg, "load", broken)
    with pytest.raises(ValueError, match="a bug"):
        cli.main(every_command(QUICK, tmp_path)["sample"])
    monkeypatch.undo()
    path, _ = _write_case("out of range count", tmp_path)
    code, text = _cli(["-v", *every_command(path, tmp_path)["sample"]], caplog)
    assert code == 2 and "Traceback" in text and "ConfigError" in text


# ------------------------------------------------------- Snakemake's own input
@pytest.mark.slow
def test_config_override_of_a_block_by_an_empty_mapping_is_refused(tmp_path):
    """``--config methods={}`` would merge into methods and change nothing: refused."""
    proc = snakemake(tmp_path, "-n", "--config", "methods={}", check=False)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 2 and "Building DAG" not in text
    assert "invalid config: --config methods={} changes nothing" in text
    assert "--configfile" in _message(text)
    assert proc.stderr.splitlines() == [_message(text)], text  # one line, nothing after it


@pytest.fixture
def read_only_results(tmp_path):
    """A working directory whose (empty) results/ is a read-only bind mount (needs root and
    mount permission; skipped, saying why, elsewhere)."""
    results = tmp_path / "results"
    results.mkdir()
    proc = subprocess.run(["mount", "--bind", str(results), str(results)], capture_output=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot bind-mount here: {proc.stderr.decode().strip()}")
    try:
        subprocess.run(["mount", "-o", "remount,bind,ro", str(results)], check=True)
        yield tmp_path
    finally:
        subprocess.run(["umount", str(results)], check=False)


@pytest.mark.slow
def test_an_unwritable_results_directory_is_the_last_line_and_nothing_after(read_only_results):
    """The check runs when jobs are about to start (Snakemake's banner and job table come
    first); its one line ends the output, exit 2 (before: a WorkflowError header, the line,
    then the Snakefile's frames)."""
    proc = snakemake(read_only_results, "--cores", "1", check=False)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert lines[-1] == (
        "cannot write to results: Read-only file system; nothing was run and nothing was "
        "removed (make results writable, or run elsewhere with --directory)"
    ), proc.stderr[-3000:]
    assert "WorkflowError" not in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow
def test_a_configfile_replaces_default_and_snakemake_says_nothing_else(tmp_path):
    """With --configfile, default.yaml is not read, and no message claims it is extended."""
    (tmp_path / "workflow/config").mkdir(parents=True)  # where the Snakefile looks for it
    shutil.copy(ROOT / "workflow/config/default.yaml", tmp_path / "workflow/config")
    proc = snakemake(tmp_path, "-n", "--config", "seed=7")
    text = proc.stdout + proc.stderr
    assert "default.yaml" not in text and "extended" not in text
    assert "double_pendulum" in text and "pendulum" in text  # quick.yaml's systems are planned


@pytest.mark.slow
def test_a_snakefile_of_another_checkout_is_refused_in_one_line(tmp_path):
    """Validation (the Snakefile's checkout) and jobs (the installed `pdtorch`) must agree."""
    clone = tmp_path / "clone"
    clone.mkdir()
    shutil.copy(ROOT / "Snakefile", clone / "Snakefile")
    shutil.copytree(ROOT / "workflow", clone / "workflow")
    shutil.copytree(
        ROOT / "pdtorch", clone / "pdtorch", ignore=shutil.ignore_patterns("__pycache__")
    )
    workdir = tmp_path / "work"
    workdir.mkdir()

    cmd = snakemake_command(workdir, "-n")
    cmd[cmd.index("--snakefile") + 1] = str(clone / "Snakefile")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=snakemake_env())
    text = proc.stdout + proc.stderr
    assert proc.returncode == 2 and "Building DAG" not in text
    assert "runs pdtorch from" in text and str(ROOT / "pdtorch") in text
    assert str(clone / "pdtorch") in text and "pip install -e" in text
    (line,) = proc.stderr.splitlines()  # the message only: no WorkflowError header, no frames
    assert line.startswith("the jobs' `pdtorch` (") and not proc.stdout.strip(), text
