"""``shaketable figures``: a processed day's static figures for a manuscript.

Read from the day's outputs only (no reprocessing, docs/outputs.md): per processed trial
with kinematics the paper's Fig. 4 (top-floor displacement, acceleration and control
force, experiment against simulation, the uncontrolled trial of the same excitation
behind) from ``trials/<stem>/kinematics.parquet`` and ``simulation.parquet``, the
reference and the trials from ``table1.csv`` and ``summary.json``; and the fits'
residual spectrum from ``summary.json``. Drawn by :mod:`pipeline.report.plots`
(matplotlib) as PDF, PNG or SVG.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import UsageError
from pipeline.io import atomic_target, safe_join

#: The formats ``shaketable figures`` writes.
FORMATS = ("pdf", "png", "svg")


@dataclass(frozen=True)
class TableHistories:
    """A trial's time histories as its Parquet table holds them (SI units, columns
    ``t_s``, ``floor<i>_rel_disp_m``, ``floor<i>_abs_acc_m_s2``, ``control_force_N``,
    and ``piston_force_N`` where the trial shows the piston's force)."""

    t_s: np.ndarray
    rel_disp_m: np.ndarray  # (n_samples, n_floors)
    abs_acc_m_s2: np.ndarray  # (n_samples, n_floors)
    control_force_N: np.ndarray
    piston_force_N: np.ndarray | None = None


def read_histories(path: Path) -> TableHistories | None:
    """The histories of ``kinematics.parquet`` or ``simulation.parquet``; None when the
    file is missing."""
    if not path.is_file():
        return None
    import pyarrow.parquet as pq

    names = pq.read_schema(path).names
    floors = sorted(
        int(m.group(1)) for n in names if (m := re.fullmatch(r"floor(\d+)_rel_disp_m", n))
    )
    disp = [f"floor{i}_rel_disp_m" for i in floors]
    acc = [f"floor{i}_abs_acc_m_s2" for i in floors]
    piston = ["piston_force_N"] if "piston_force_N" in names else []
    table = pq.read_table(path, columns=["t_s", *disp, *acc, "control_force_N", *piston])

    def col(name: str) -> np.ndarray:
        return table.column(name).to_numpy().astype(float)

    return TableHistories(
        t_s=col("t_s"),
        rel_disp_m=np.column_stack([col(c) for c in disp]),
        abs_acc_m_s2=np.column_stack([col(c) for c in acc]),
        control_force_N=col("control_force_N"),
        piston_force_N=col("piston_force_N") if piston else None,
    )


def reference_stems(table1_csv: Path) -> dict[str, str]:
    """Per controlled trial of ``table1.csv`` (every run of a repeat group's row,
    ``run_stems``), the stem of the uncontrolled trial drawn beside it: the first trial
    of law ``none`` with the same excitation and scale (as
    :func:`pipeline.compare.find_reference` chose it; the first of the baseline's runs)."""
    if not table1_csv.is_file():
        return {}
    import pandas as pd

    df = pd.read_csv(table1_csv).drop_duplicates("stem")
    refs: dict[str, str] = {}
    for _, block in df.groupby(["excitation", "excitation_scale"], sort=False):
        none = block[block["law"] == "none"]["stem"].tolist()
        for _, row in block[block["law"] != "none"].iterrows():
            runs = row.get("run_stems")
            for stem in str(runs).split(";") if isinstance(runs, str) else [row["stem"]]:
                if none:
                    refs[str(stem)] = str(none[0])
    return refs


def day_outputs(path: Path) -> Path:
    """The processed day's folder for ``path``: itself when it holds a
    ``summary.json``, else (a raw day folder) ``reports/<name>``."""
    for folder in (path, Path("reports") / path.name):
        if (folder / "summary.json").is_file():
            return folder
    raise UsageError(
        f"{path} is not a processed day (no summary.json there or in "
        f"reports/{path.name}): run `shaketable run` first"
    )


def _save(fig: Any, path: Path, fmt: str) -> Path:
    from pipeline.report.plots import save_figure

    with atomic_target(path) as tmp:
        save_figure(fig, tmp, fmt)
    return path


def write_figures(day: Path, out: Path | None = None, fmt: str = "pdf") -> list[Path]:
    """Write the static figures of the processed day ``day`` (its output folder, or
    the raw day folder whose outputs are in ``reports/<name>``) into ``out`` (default
    ``<outputs>/figures``): ``<stem>-time-histories.<fmt>`` per processed trial and
    ``residual-spectrum.<fmt>``. Returns the files written."""
    if fmt not in FORMATS:
        raise UsageError(f"--format {fmt!r}: one of {', '.join(FORMATS)}")
    from pipeline.report import plots

    src = day_outputs(Path(day))
    out = Path(out) if out is not None else src / "figures"
    summary = json.loads((src / "summary.json").read_text())
    model = summary.get("model") if isinstance(summary.get("model"), dict) else {}
    control_floor = int(model.get("control_floor") or 1)
    refs = reference_stems(src / "table1.csv")
    written: list[Path] = []
    histories: dict[str, TableHistories | None] = {}

    def kin(stem: str) -> TableHistories | None:
        if stem not in histories:
            histories[stem] = read_histories(safe_join(src, "trials", stem, "kinematics.parquet"))
        return histories[stem]

    for trial in summary.get("trials", []):
        stem = str(trial.get("stem", ""))
        exp = kin(stem) if stem and trial.get("status") == "processed" else None
        if exp is None:
            continue
        ref_stem = refs.get(stem, "")
        fig = plots.time_histories(
            exp,
            read_histories(safe_join(src, "trials", stem, "simulation.parquet")),
            kin(ref_stem) if ref_stem else None,
            n_stories=exp.rel_disp_m.shape[1],
            control_floor=control_floor,
            ref_label=ref_stem,
        )
        written.append(_save(fig, safe_join(out, f"{stem}-time-histories.{fmt}"), fmt))
    residual = plots.residual_spectrum(dict(model.get("residual_spectrum") or {}))
    if residual is not None:
        written.append(_save(residual, out / f"residual-spectrum.{fmt}", fmt))
    return written
