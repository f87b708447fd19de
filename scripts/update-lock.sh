#!/usr/bin/env bash
# Refresh requirements-lock.txt, the exact versions both README commands install.
#
#     bash scripts/update-lock.sh
#
# Resolves pyproject.toml's ranges (with the `test` extra) to the newest releases on the
# package registry, for every platform and Python >= 3.11 at once (uv's universal
# resolution, one version of each package where one fits them all). uv comes from the
# registry into a throw-away venv. After a refresh: rebuild the embedded day and the
# paper study under the new lock and commit them with it (docs/contributing.md,
# "Dependencies").
set -euo pipefail
cd "$(dirname "$0")/.."
tool_dir="$(mktemp -d)"
trap 'rm -rf "$tool_dir"' EXIT
python3 -m venv "$tool_dir/venv"
"$tool_dir/venv/bin/pip" install -q 'uv>=0.9,<1'
"$tool_dir/venv/bin/uv" pip compile pyproject.toml --extra test \
    --universal --fork-strategy fewest --python-version 3.11 \
    --annotation-style line --custom-compile-command "bash scripts/update-lock.sh" \
    --output-file requirements-lock.txt
