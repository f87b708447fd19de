"""The ``shaketable paper`` command handler."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.paper.config import DEFAULT_CONFIG, load_paper_config
from pipeline.paper.report import run_paper

__all__ = ["cli"]


def cli(args: argparse.Namespace) -> int:
    """``shaketable paper [--out DIR] [--config TOML]``."""
    cfg_arg = getattr(args, "config", None)
    config_path = (
        Path(cfg_arg) if cfg_arg else (DEFAULT_CONFIG if DEFAULT_CONFIG.is_file() else None)
    )
    cfg = load_paper_config(config_path)
    out = Path(getattr(args, "out", None) or "reports/paper")
    summary = run_paper(cfg, out, config_path=config_path)
    for r in summary["rows"]:
        lab = r["label"]
        pd_, pa = r["paper_disp_reduction_pct"], r["paper_acc_reduction_pct"]
        paper = "" if pd_ is None else f"   paper {pd_:.1f} / {pa:.1f}"
        print(
            f"{lab:22s} {r['peak_force_kN']:.3f} kN  disp -{r['disp_reduction_pct']:5.1f} %"
            f"  acc -{r['acc_reduction_pct']:5.1f} %{paper}"
        )
    print(f"wrote {out}/index.html ({summary['elapsed_s']:.1f} s)")
    return 0
