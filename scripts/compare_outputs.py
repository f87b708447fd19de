#!/usr/bin/env python3
"""Compare two processed days file by file, ignoring the documented run-specific fields.

    python scripts/compare_outputs.py OLD_OUT NEW_OUT [--ignore-code-version]

Used to show that a change of code shape changes no output: JSON files are compared
value by value (``generated_at``, ``elapsed_s`` and, with ``--ignore-code-version``,
``code_version`` and the manifest's stage keys skipped), HTML/CSV/TeX text with those
values masked, Parquet tables exactly (same columns, same bits), ``.rrd`` recordings
with ``rerun rrd compare``. Prints one line per differing file and a summary; exits 1
if anything differs.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

#: Documented as run-specific in docs/outputs.md ("Reproducibility").
RUN_SPECIFIC = {"generated_at", "elapsed_s", "elapsed", "started_at", "finished_at", "executor"}
CODE_SPECIFIC = {"code_version", "day_key"}
#: Cache bookkeeping (mtimes, sizes, stage keys): not an output a user reads.
SKIP_FILES = {"manifest.json"}


def _json_diff(a: Any, b: Any, path: str, skip: set[str], out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in skip:
                continue
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'new' if k in b else 'old'}")
                continue
            _json_diff(a[k], b[k], f"{path}/{k}", skip, out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} vs {len(b)} items")
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _json_diff(x, y, f"{path}[{i}]", skip, out)
    elif a != b and not (
        isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b)
    ):
        out.append(f"{path}: {str(a)[:60]!r} vs {str(b)[:60]!r}")


def _mask(text: str, values: list[str]) -> str:
    for v in values:
        if v:
            text = text.replace(v, "<masked>")
    text = re.sub(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?Z?", "<time>", text)
    return text


def _masked_values(root: Path, ignore_code: bool) -> list[str]:
    vals: list[str] = []
    s = root / "summary.json"
    if s.exists():
        prov = json.loads(s.read_text()).get("provenance", {})
        for k in ("generated_at", "elapsed_s", "executor") + (
            ("code_version", "day_key") if ignore_code else ()
        ):
            if k in prov:
                vals.append(str(prov[k]))
    return vals


def compare(old: Path, new: Path, ignore_code: bool) -> list[str]:
    skip = RUN_SPECIFIC | (CODE_SPECIFIC if ignore_code else set())
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    files_old = {
        p.relative_to(old) for p in old.rglob("*") if p.is_file() and ".cache" not in p.parts
    }
    files_new = {
        p.relative_to(new) for p in new.rglob("*") if p.is_file() and ".cache" not in p.parts
    }
    diffs = [f"{p}: only in old" for p in sorted(files_old - files_new)]
    diffs += [f"{p}: only in new" for p in sorted(files_new - files_old)]
    mask_old, mask_new = _masked_values(old, ignore_code), _masked_values(new, ignore_code)
    for rel in sorted(files_old & files_new):
        a, b = old / rel, new / rel
        if str(rel) in SKIP_FILES or a.read_bytes() == b.read_bytes():
            continue
        suffix = rel.suffix
        if suffix == ".json":
            out: list[str] = []
            _json_diff(json.loads(a.read_text()), json.loads(b.read_text()), "", skip, out)
            diffs += [f"{rel}{d}" for d in out]
        elif suffix in (".html", ".csv", ".tex", ".txt", ".md"):
            ta, tb = _mask(a.read_text(), mask_old), _mask(b.read_text(), mask_new)
            if ta != tb:
                la, lb = ta.splitlines(), tb.splitlines()
                first = next(
                    (i for i, (x, y) in enumerate(zip(la, lb, strict=False)) if x != y),
                    min(len(la), len(lb)),
                )
                diffs.append(f"{rel}: text differs from line {first + 1}")
        elif suffix == ".parquet":
            da, db = pd.read_parquet(a), pd.read_parquet(b)
            if list(da.columns) != list(db.columns):
                diffs.append(f"{rel}: columns differ")
            elif not all(
                np.array_equal(da[c].to_numpy(), db[c].to_numpy(), equal_nan=True) for c in da
            ):
                diffs.append(f"{rel}: values differ")
        elif suffix == ".rrd":
            r = subprocess.run(
                [rerun, "rrd", "compare", "--unordered", str(a), str(b)],
                capture_output=True,
                text=True,
            )
            if r.returncode != 0:
                diffs.append(f"{rel}: rerun rrd compare: {(r.stdout + r.stderr).strip()[:200]}")
        else:
            diffs.append(f"{rel}: bytes differ")
    return diffs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--ignore-code-version", action="store_true")
    args = ap.parse_args()
    diffs = compare(args.old, args.new, args.ignore_code_version)
    for d in diffs:
        print(d)
    n = sum(1 for p in args.old.rglob("*") if p.is_file() and ".cache" not in p.parts)
    print(f"{len(diffs)} differences over {n} files")
    return 1 if diffs else 0


if __name__ == "__main__":
    raise SystemExit(main())
