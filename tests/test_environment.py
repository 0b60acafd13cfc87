"""The lock file, the environment against it, and the package's code hash (pdtorch.environment)."""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from pdtorch import environment
from pdtorch.environment import Difference, canonical, differences, read_lock

LOCK = ROOT / "requirements.lock"


def pins(text: str) -> dict[str, str]:
    return read_lock(text)


def test_the_lock_pins_every_package_with_hashes_and_the_cpu_torch():
    text = LOCK.read_text()
    locked = pins(text)
    assert locked["torch"].endswith("+cpu")
    assert not [n for n in locked if n.startswith("nvidia-")], "a CUDA torch build is locked"
    # pip's hash-checking mode is all or nothing: every pin needs its hashes
    blocks = re.split(r"\n(?=[a-z0-9])", text[text.index("\n" + next(iter(locked))) :])
    without = [b.split()[0] for b in blocks if b.strip() and "--hash=sha256:" not in b]
    assert not without, f"pins without a hash: {without}"
    for extra in ("pytest", "ruff", "snakefmt", "snakemake-executor-plugin-slurm", "rocrate"):
        assert canonical(extra) in locked, f"{extra} (an extra or dependency) is not locked"


def test_the_torch_hash_is_the_installed_wheels_when_it_lies_on_disk():
    found = sorted(Path("/opt/wheels").glob("torch-*+cpu-*.whl"))
    if not found:
        pytest.skip("no CPU torch wheel in /opt/wheels on this machine (pip's find-links here)")
    digest = hashlib.sha256(found[-1].read_bytes()).hexdigest()
    block = LOCK.read_text().split("\ntorch==", 1)[1].split("\n#", 1)[0]
    assert f"--hash=sha256:{digest}" in block


def test_pip_freeze_is_the_lock():
    """The venv the tests run in was installed from the lock (README quick start): every
    package `pip freeze` lists is locked at that version, and every locked one is there."""
    out = subprocess.run(
        [sys.executable, "-m", "pip", "freeze", "--all"], capture_output=True, text=True, check=True
    ).stdout
    frozen = {
        canonical(m[1]): m[2]
        for line in out.splitlines()
        if (m := re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)$", line))
    }
    frozen.pop("pip", None)  # the venv's own installer, not locked
    locked = pins(LOCK.read_text())
    diffs = differences(locked, frozen)
    assert not diffs, (
        "this environment is not the lock's (install it with `pip install -r "
        "requirements.lock`): " + ", ".join(d.line() for d in diffs)
    )


def test_differences_name_both_versions_and_absent_packages():
    locked = {"numpy": "2.4.6", "scipy": "1.17.1", "torch": "2.13.0+cpu"}
    installed = {"numpy": "2.5.0", "torch": "2.13.0+cpu", "extra-pkg": "1.0"}
    assert differences(locked, installed) == [
        Difference("extra-pkg", None, "1.0"),
        Difference("numpy", "2.4.6", "2.5.0"),
        Difference("scipy", "1.17.1", None),
    ]
    assert Difference("numpy", "2.4.6", "2.5.0").line() == "numpy 2.5.0 (lock: 2.4.6)"
    assert Difference("scipy", "1.17.1", None).line() == "scipy not installed (lock: 1.17.1)"


def test_read_lock_parses_pins_and_refuses_a_file_without_any():
    text = "# header\nFoo_Bar==1.2 \\\n    --hash=sha256:ab\n    # via x\nbaz==0.1+local\n"
    assert read_lock(text) == {"foo-bar": "1.2", "baz": "0.1+local"}
    with pytest.raises(environment.InputError, match="no `name==version` pins"):
        read_lock("just some text\n", "x.lock")


def test_lock_comparison_of_the_running_environment_is_one_line():
    comparison = environment.lock_comparison(LOCK)
    line = comparison.line()
    assert "\n" not in line and "requirements.lock" in line
    assert comparison.packages == len(pins(LOCK.read_text()))


def _independent_hash(root) -> str:
    """The documented definition, written again: sorted relative paths, each with its bytes."""
    digest = hashlib.sha256()
    files = [
        p
        for p in root.rglob("*")
        if p.is_file() and p.suffix in environment.CODE_SUFFIXES and "__pycache__" not in p.parts
    ]
    for p in sorted(files, key=lambda p: p.relative_to(root).as_posix()):
        rel, data = p.relative_to(root).as_posix().encode(), p.read_bytes()
        digest.update(b"%d:%s\n%d:" % (len(rel), rel, len(data)) + data)
    return digest.hexdigest()


def test_vendored_copies_are_not_installed_distributions(tmp_path, monkeypatch):
    # setuptools puts its _vendor directory on sys.path when imported; CI once failed
    # because the report's process and the test's counted different package sets
    vendor = tmp_path / "somepkg" / "_vendor"
    (vendor / "fakedist-9.9.dist-info").mkdir(parents=True)
    (vendor / "fakedist-9.9.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: fakedist\nVersion: 9.9\n"
    )
    site = tmp_path / "_vendor" / "site"  # an environment below a `_vendor` path still counts
    (site / "otherdist-1.0.dist-info").mkdir(parents=True)
    (site / "otherdist-1.0.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: otherdist\nVersion: 1.0\n"
    )
    monkeypatch.syspath_prepend(str(vendor))
    monkeypatch.syspath_prepend(str(site))
    installed = environment.installed_versions()
    assert installed["otherdist"] == "1.0"
    assert "fakedist" not in installed


def test_importing_setuptools_does_not_change_the_comparison():
    script = (
        "from pdtorch import environment as e; before = e.installed_versions(); "
        "import setuptools, torch.utils.cpp_extension; "
        "assert e.installed_versions() == before, "
        "set(e.installed_versions()) ^ set(before)"
    )
    subprocess.run([sys.executable, "-c", script], check=True, timeout=120)


def test_code_hash_covers_code_files_only_and_changes_with_one_byte(tmp_path):
    pkg = tmp_path / "pdtorch"
    shutil.copytree(environment.PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    base = environment.code_hash(pkg)
    assert base == _independent_hash(pkg) == environment.code_hash()
    covered = {p.suffix for p in environment.code_files(pkg)}
    assert {".py", ".cpp", ".yaml", ".html"} <= covered
    # caches, build products and data files are not code
    (pkg / "__pycache__").mkdir(exist_ok=True)
    (pkg / "__pycache__" / "x.py").write_text("cached")
    (pkg / "kernels" / "build.so").write_bytes(b"\0")
    (pkg / "notes.txt").write_text("not code")
    assert environment.code_hash(pkg) == base
    # one byte of one file
    target = pkg / "kernels" / "chebyshev.cpp"
    data = bytearray(target.read_bytes())
    data[100] ^= 1
    target.write_bytes(bytes(data))
    assert environment.code_hash(pkg) != base
    data[100] ^= 1
    target.write_bytes(bytes(data))
    assert environment.code_hash(pkg) == base
    # a renamed file, same bytes
    (pkg / "errors.py").rename(pkg / "errors2.py")
    assert environment.code_hash(pkg) != base


def test_the_conda_environment_installs_the_same_pins():
    """workflow/envs/pdtorch.yaml takes pins.txt as constraints: the lock's pins exactly."""
    envs = ROOT / "workflow" / "envs"
    assert "-c pins.txt" in (envs / "pdtorch.yaml").read_text()
    assert pins((envs / "pins.txt").read_text()) == pins(LOCK.read_text())
    assert "--hash" not in (envs / "pins.txt").read_text()


def test_pdtorch_check_compares_the_environment_with_the_lock():
    proc = subprocess.run(
        [sys.executable, "-m", "pdtorch.cli", "check", "--config"]
        + [str(ROOT / "workflow" / "config" / "quick.yaml")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert environment.lock_comparison(LOCK).line() in proc.stderr
    assert f"code hash {environment.code_hash()}" in proc.stderr
