"""The day page's validation section: the ``validation`` block of ``summary.json``
(identification, reconstruction, re-simulation and loop health against the virtual lab's
truth) as readable tables (:func:`validation_context`); the whole block is shown beside
it as a generic tree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["validation_context"]


# ------------------------------------------------------------------ validation

#: Identification quantities of ``validation.identification``: label, factor to the
#: shown unit, significant digits.
_ID_QUANTITIES: dict[str, tuple[str, float, int]] = {
    "frequencies_hz": ("Natural frequencies (Hz), as tested", 1.0, 5),
    "damping_ratios": ("Damping ratios (%), as tested", 100.0, 3),
    "story_stiffness_N_per_m": ("Story stiffness, frame alone (kN/m)", 1e-3, 5),
    "tested_story_stiffness_N_per_m": ("Story stiffness, as tested (kN/m)", 1e-3, 5),
    "tendon_horizontal_stiffness_N_per_m": ("Tendon horizontal stiffness (kN/m)", 1e-3, 5),
    "masses_kg": ("Floor masses (kg)", 1.0, 5),
    "actuator_bandwidth_hz": ("Actuator bandwidth (Hz)", 1.0, 4),
    "actuator_delay_s": ("Actuator delay (ms)", 1e3, 4),
    "actuator_gain": ("Actuator gain", 1.0, 4),
}

#: Per-trial columns of ``validation.reconstruction`` / ``validation.simulation``.
_TRIAL_ERROR_COLUMNS: tuple[tuple[str, str], ...] = (
    ("disp_rms_err_pct", "disp. RMS error (%)"),
    ("vel_rms_err_pct", "vel. RMS error (%)"),
    ("acc_rms_err_pct", "acc. RMS error (%)"),
    ("force_rms_err_pct", "force RMS error (%)"),
    ("peak_disp_err_pct", "peak disp. error (%)"),
    ("peak_acc_err_pct", "peak acc. error (%)"),
    ("peak_force_err_pct", "peak force error (%)"),
)


def _num(v: Any) -> float | None:
    if isinstance(v, bool | np.bool_) or not isinstance(v, int | float | np.integer | np.floating):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _sig_text(v: Any, factor: float = 1.0, digits: int = 4) -> str:
    """A number (or list of numbers) with ``digits`` significant digits; ``–`` if absent."""
    if isinstance(v, list | tuple | np.ndarray):
        return ", ".join(_sig_text(x, factor, digits) for x in v)
    f = _num(v)
    return "–" if f is None else f"{f * factor:.{digits}g}"


def _signed_text(v: Any, decimals: int = 2) -> str:
    if isinstance(v, list | tuple | np.ndarray):
        return ", ".join(_signed_text(x, decimals) for x in v)
    f = _num(v)
    return "–" if f is None else f"{f:+.{decimals}f}"


def _identification_rows(ident: Mapping[str, Any]) -> list[list[str]]:
    rows: list[list[str]] = []
    keys = [k for k in _ID_QUANTITIES if k in ident]
    keys += [k for k in ident if k not in _ID_QUANTITIES]
    for key in keys:
        q = ident[key]
        if not isinstance(q, Mapping):
            continue
        if "identified" in q and "true" in q:
            label, factor, digits = _ID_QUANTITIES.get(key, (key, 1.0, 4))
            if "error_pct" in q:
                err = f"{_signed_text(q['error_pct'])} %"
            elif "error_ms" in q:
                err = f"{_signed_text(q['error_ms'], 3)} ms"
            else:
                err = "–"
            if "target_pct" in q:
                target = f"± {_sig_text(q['target_pct'])} %"
            elif "target_ms" in q:
                target = f"± {_sig_text(q['target_ms'])} ms"
            else:
                target = ""
            within = q.get("within_target")
            rows.append(
                [
                    label,
                    _sig_text(q["identified"], factor, digits),
                    _sig_text(q["true"], factor, digits),
                    err,
                    target,
                    "" if within is None else ("yes" if within else "NO"),
                ]
            )
        elif "rel_frobenius_err_pct" in q:
            rows.append(
                [
                    f"{key} (relative Frobenius error)",
                    "",
                    "",
                    f"{_sig_text(q['rel_frobenius_err_pct'], 1.0, 3)} %",
                    "",
                    "",
                ]
            )
    return rows


def _trial_error_frame(block: Mapping[str, Any], extra: Sequence[str] = ()) -> dict[str, Any]:
    """Per-trial summary errors: ``{"columns": [...], "rows": [(stem, [texts])]}``."""
    trials = {str(k): v for k, v in block.items() if isinstance(v, Mapping)}
    present = [
        (k, label) for k, label in _TRIAL_ERROR_COLUMNS if any(k in v for v in trials.values())
    ]
    cols = [k for k in extra if any(k in v for v in trials.values())]
    rows = []
    for stem, v in trials.items():
        cells = [_signed_text(v.get(k), 2) if "peak" in k else _sig_text(v.get(k), 1.0, 3)
                 for k, _ in present]  # fmt: skip
        cells += [str(v.get(k, "")) for k in cols]
        rows.append((stem, cells))
    return {"columns": [label for _, label in present] + cols, "rows": rows}


def validation_context(validation: Mapping[str, Any]) -> dict[str, Any] | None:
    """A readable summary of the ``validation`` block: identification against truth,
    and per-trial reconstruction and re-simulation errors (the full block is shown
    beside it as a generic tree)."""
    if not validation:
        return None
    ident = validation.get("identification")
    recon = validation.get("reconstruction")
    sim = validation.get("simulation")
    all_within = ident.get("all_within_target") if isinstance(ident, Mapping) else None
    notes = validation.get("notes")
    return {
        "identification": _identification_rows(ident) if isinstance(ident, Mapping) else [],
        "all_within": all_within if isinstance(all_within, bool) else None,
        "reconstruction": _trial_error_frame(recon) if isinstance(recon, Mapping) else None,
        "simulation": (
            _trial_error_frame(sim, extra=("feedback",)) if isinstance(sim, Mapping) else None
        ),
        "notes": [str(n) for n in notes] if isinstance(notes, list | tuple) else [],
        "error": str(validation["error"]) if "error" in validation else "",
        "loop_health": _loop_validation_rows(validation.get("loop_health")),
    }


def _loop_validation_rows(block: Any) -> list[tuple[str, list[str]]]:
    """Per trial of ``validation.loop_health``: pre-start force RMS measured and true
    (% of u_max), limit cycle flagged and true, gain margin identified and true, its
    error (%), critical frequency predicted against the true force's peak."""
    if not isinstance(block, Mapping):
        return []
    rows = []
    for stem, v in block.items():
        if not isinstance(v, Mapping):
            continue
        pre_block = v.get("pre_start")
        pre: Mapping[str, Any] = pre_block if isinstance(pre_block, Mapping) else {}
        u = _num(v.get("u_max_N")) or math.nan

        def pct(x: Any, u: float = u) -> str:
            f = _num(x)
            return "–" if f is None or not u > 0 else f"{100 * f / u:.1f}"

        def yes(x: Any) -> str:
            return "–" if not isinstance(x, bool) else ("yes" if x else "no")

        rows.append((str(stem), [
            pct(pre.get("force_rms_N")), pct(pre.get("true_force_rms_N")),
            yes(v.get("limit_cycle")), yes(v.get("true_limit_cycle")),
            _sig_text(v.get("gain_margin"), 1.0, 4), _sig_text(v.get("true_gain_margin"), 1.0, 4),
            _signed_text(v.get("gain_margin_err_pct"), 2),
            _sig_text(v.get("critical_hz"), 1.0, 4), _sig_text(pre.get("true_dominant_hz"), 1.0, 4),
        ]))  # fmt: skip
    return rows
