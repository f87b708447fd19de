"""Rows of a Table 1 (``pipeline.compare.table1``'s columns that the summaries of it read)
built by hand, with known reductions."""

from __future__ import annotations


def table1_row(exc: str, law: str, order: float, floor: int, source: str, d: float, a: float,
               flags: object = "", **extra: object) -> dict[str, object]:  # fmt: skip
    """One row: excitation ``exc`` at scale 0.25, ``d`` / ``a`` the displacement and
    acceleration reductions (%), ``flags`` the marks; ``extra`` further columns."""
    return {
        "excitation": exc,
        "excitation_scale": 0.25,
        "law": law,
        "order": order,
        "floor": floor,
        "source": source,
        "disp_reduction_pct": d,
        "acc_reduction_pct": a,
        "flags": flags,
        **extra,
    }
