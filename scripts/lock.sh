#!/usr/bin/env bash
# Refresh requirements.lock: every package of pdtorch's dependencies and its `test` and
# `slurm` extras at an exact version, with the SHA-256 of each of its files (uv pip compile,
# for this platform and Python 3.11). The CPU build of torch is the wheel in pip's configured
# find-links (`pip config list`; here /opt/wheels), which uv does not read itself: it is passed
# on, so the lock pins, with its hash, the very wheel that pip installs. (pip-compile, which
# reads pip's configuration itself, gives the same pins and hashes, in ten times the time.)
# Usage: scripts/lock.sh   (from anywhere; under a minute)
set -euo pipefail
cd "$(dirname "$0")/.."
tools="$(mktemp -d)"
trap 'rm -rf "$tools"' EXIT
# uv in a throwaway venv: the project's own venv holds the locked packages only
python3.11 -m venv "$tools"
"$tools/bin/pip" install --quiet "uv==0.13.8"
where=()
for key in find-links; do
    for value in $(python3.11 -m pip config get "global.$key" 2>/dev/null || true); do
        where+=("--$key" "$value")
    done
done
"$tools/bin/uv" pip compile pyproject.toml --quiet --extra test --extra slurm \
    --generate-hashes --python-version 3.11 --no-emit-find-links --no-emit-index-url \
    --custom-compile-command "scripts/lock.sh" "${where[@]}" --output-file requirements.lock
if grep -q '^nvidia-' requirements.lock; then
    echo "requirements.lock pulls a CUDA build of torch (nvidia-* packages); no CPU wheel found" >&2
    exit 1
fi
# the same pins without hashes, for workflow/envs/pdtorch.yaml (--sdm conda): pip constraints
# with hashes would put its editable install of pdtorch in hash-checking mode, which refuses it
{
    echo "# The pins of requirements.lock without their hashes (written by scripts/lock.sh)."
    grep -o '^[a-z0-9][^ ]*==[^ ]*' requirements.lock
} > workflow/envs/pins.txt
echo "requirements.lock: $(grep -c '^[a-z0-9]' requirements.lock) packages"
