"""``shaketable inspect raw/<day>``: the table of a day's trials, laws, status and flags."""

from __future__ import annotations

from collections.abc import Iterable

from pipeline.data import Trial
from pipeline.ingest.errors import IngestError


def _printable(s: str, width: int | None = None) -> str:
    s = "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)
    return s if width is None or len(s) <= width else s[: width - 1] + "…"


def format_day_table(items: Iterable[Trial | IngestError]) -> str:
    """The ``shaketable inspect`` table of a day."""
    head = (
        "file",
        "trial_id",
        "kind",
        "law",
        "order",
        "dur_s",
        "n_ch",
        "daq_hz",
        "status",
        "flags",
    )
    rows: list[tuple[str, ...]] = []
    notes: list[str] = []
    for it in items:
        if isinstance(it, IngestError):
            rows.append((it.path.name, "-", "-", "-", "-", "-", "-", "-", "ERROR", "-"))
            notes.append(f"{it.path.name}: ERROR {_printable(it.problem)}")
            continue
        order = (
            "-"
            if it.controller is None or it.controller.order is None
            else str(it.controller.order)
        )
        rows.append(
            (
                it.path.name,
                _printable(it.meta.trial_id, 24),
                it.meta.kind,
                it.meta.control_law,
                order,
                f"{it.t_s[-1]:.1f}",
                str(len(it.channels)),
                f"{it.daq_rate_hz:g}",
                it.status,
                str(len(it.flags)),
            )
        )
        notes += [f"{it.path.name}: {_printable(str(f))}" for f in it.flags]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
        for r in [head, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    if notes:
        lines += ["", "flags and errors:"] + [f"  {x}" for x in notes]
    return "\n".join(lines)
