#!/usr/bin/env bash
# Run the test suite against the newest releases, without the lock.
#
#     bash scripts/check-latest.sh [PYTEST ARGS...]
#
# Makes a fresh venv (.venv-latest, or $LATEST_VENV), installs the package with its
# `test` extra from pyproject.toml's ranges alone (the newest releases that fit),
# prints the versions it got that differ from requirements-lock.txt, and runs pytest.
# The test that needs the locked versions (the byte-for-byte rebuild of the embedded
# day) skips itself here and says why; every other test must pass. Run it before a lock
# refresh (scripts/update-lock.sh) and now and then, to see a new release's effect early.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${LATEST_VENV:-.venv-latest}"
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/pip" install -q --upgrade pip
"$venv/bin/pip" install -q --upgrade --upgrade-strategy eager -e '.[test]'
echo "newest releases installed (where they differ from requirements-lock.txt):"
"$venv/bin/python" - <<'PY'
from tests.builders.lock import lock_mismatches

diffs = lock_mismatches()
for name, (locked, installed) in sorted(diffs.items()):
    print(f"  {name}: {installed} (lock {locked})")
if not diffs:
    print("  none: the newest releases are the locked ones")
PY
# Not CI: here the versions differ from the lock on purpose.
env -u CI "$venv/bin/python" -m pytest "$@"
