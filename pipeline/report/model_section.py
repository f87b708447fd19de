"""The identified-model section of the day's report: the model's values with their
stated standard errors, the structural model, the actuator's servo order and the velocity
chain's low-pass order the data chose and why, the fits' reduced
chi-square and Birge ratio (:func:`model_context`, rendered by ``index.html.jinja``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from pipeline.data import IdentifiedModel, find_step
from pipeline.report import interactive
from pipeline.report.layout import error_decimals

__all__ = [
    "actuator_rows",
    "agreement_rows",
    "fit_rows",
    "model_context",
    "structure_model_rows",
    "velocity_chain_rows",
    "with_err",
]


def with_err(
    values: Any, errs: Any, decimals: int, factor: float = 1.0, nan_note: str = ""
) -> list[str]:
    """``value ± error`` texts; a NaN error gives ``value`` and ``nan_note``."""
    v = np.atleast_1d(np.asarray(values, dtype=float)) * factor
    e = None if errs is None else np.atleast_1d(np.asarray(errs, dtype=float)) * factor
    out = []
    for i, x in enumerate(v):
        if e is not None and i < e.size and np.isfinite(e[i]):
            d = error_decimals(float(e[i]), decimals)
            out.append(f"{x:.{d}f} ± {e[i]:.{d}f}")
        elif e is not None and i < e.size and nan_note:
            out.append(f"{x:.{decimals}f} ({nan_note})")
        else:
            out.append(f"{x:.{decimals}f}")
    return out


def structure_model_rows(model: IdentifiedModel) -> list[tuple[str, str]]:
    """The structural model the data chose, both criteria, and the general model's
    stiffness matrix."""
    st = find_step(model.steps, "identify_structure")
    sel = None if st is None else st.params.get("model_selection")
    if not isinstance(sel, dict):
        return [("Structural model", model.structure_model)]
    rows = [
        _choice_row(
            "Structural model",
            sel,
            model.structure_model,
            ("shear", "general"),
            "the shear building",
        )
    ]
    if model.stiffness_K_N_per_m is not None:
        K = np.asarray(model.stiffness_K_N_per_m, float) * 1e-3
        rows.append(
            (
                "Stiffness matrix K, frame alone (kN/m)",
                "; ".join(" ".join(f"{x:.1f}" for x in row) for row in K),
            )
        )
    return rows


def mass_scale_rows(model: IdentifiedModel) -> list[tuple[str, str]]:
    """The masses' scale from the measured control force, and whether the model uses
    it (else why not), where it was measured."""
    if model.mass_scale is None:
        return []
    st = find_step(model.steps, "identify_mass_scale")
    value = with_err(model.mass_scale, model.stderr.get("mass_scale"), 4)[0]
    if model.mass_scale_used:
        text = f"{value}: masses, stiffness and damping scaled"
    else:
        reason = "" if st is None else str(st.params.get("reason", ""))
        text = f"{value}: not used, the weighed masses kept ({reason})"
    return [("Mass scale, dynamic / weighed, from the control force", text)]


def _choice_row(
    what: str, sel: dict[str, Any], chosen: str, names: tuple[str, str], simpler_text: str
) -> tuple[str, str]:
    """A model choice (:func:`pipeline.identify.model_choice.choose_model`'s record
    ``sel`` between ``names``, simpler first) as a row: the one chosen and why, both
    BICs and reduced chi-squares."""
    a, b = names
    label = {n: n.replace("_", " ") for n in names}
    text = (
        f"{chosen} (BIC: {label[a]} {float(sel[a]['bic']):.6g}, "
        f"{label[b]} {float(sel[b]['bic']):.6g}; reduced chi-square: {label[a]} "
        f"{float(sel[a]['reduced_chi2']):.3g}, {label[b]} "
        f"{float(sel[b]['reduced_chi2']):.3g})"
    )
    why = (
        f"{simpler_text} suffices: its reduced chi-square is within the fit-quality limit"
        if sel.get(f"{a}_suffices")
        else "the lower BIC"
    )
    return (f"{what} ({why})", text)


def actuator_rows(model: IdentifiedModel) -> list[tuple[str, str]]:
    """The actuator: bandwidth, delay, gain, the servo order the data chose and why,
    and for order 2 the valve, the oil column and the series compliance."""
    a = model.actuator
    rows = [
        ("Actuator bandwidth (Hz)", with_err(a.bandwidth_hz, a.bandwidth_hz_stderr, 2)[0]),
        ("Actuator delay (ms)", with_err(a.delay_s, a.delay_s_stderr, 2, 1e3)[0]),
        ("Actuator gain", with_err(a.gain, a.gain_stderr, 3)[0]),
    ]
    st = find_step(model.steps, "identify_actuator")
    sel = None if st is None else st.params.get("servo_order_selection")
    if isinstance(sel, dict):
        chosen = f"order {a.servo_order}"
        rows.append(
            _choice_row("Actuator servo order", sel, chosen, ("order_1", "order_2"), "order 1")
        )
    if a.servo_order == 2:
        rows += [
            ("Servo valve natural frequency (Hz)",
             with_err(a.valve_natural_hz, a.valve_natural_hz_stderr, 1)[0]),
            ("Servo valve damping ratio",
             with_err(a.valve_damping_ratio, a.valve_damping_ratio_stderr, 2)[0]),
            ("Oil column resonance (Hz)", with_err(a.oil_column_hz, a.oil_column_hz_stderr, 1)[0]),
            ("Oil column damping ratio",
             with_err(a.oil_column_damping_ratio, a.oil_column_damping_ratio_stderr, 2)[0]),
            ("Series compliance k_h / (k_h + k_oil), from the locked brace",
             f"{a.series_compliance_ratio:.4f}"),
        ]  # fmt: skip
    return rows


def velocity_chain_rows(model: IdentifiedModel) -> list[tuple[str, str]]:
    """The analog velocity chain identified from the data: low-pass corner and order
    (every order's reduced chi-square and BIC), the differentiator's corner, the gain
    (1 where the channels' sensitivities are right), the band and floors it pooled."""
    vc = model.velocity_chain
    if vc is None:
        st = find_step(model.steps, "identify_velocity_chain")
        why = "" if st is None else str(st.params.get("reason", ""))
        return [("Velocity chain", f"not identified from the data ({why})")]
    st = find_step(model.steps, "identify_velocity_chain")
    orders = {} if st is None else st.params.get("orders", {})
    fits = "; ".join(
        f"{k.replace('_', ' ')}: {float(v['reduced_chi2']):.3g} (BIC {float(v['bic']):.6g})"
        for k, v in orders.items()
    )
    return [
        (f"Velocity chain low-pass (Hz), Butterworth of order {vc.lowpass_order} (reduced "
         f"chi-square by order: {fits})", with_err(vc.lowpass_hz, vc.lowpass_hz_stderr, 2)[0]),
        ("Velocity chain differentiator corner (Hz)",
         with_err(vc.differentiator_hz, vc.differentiator_hz_stderr, 1)[0]),
        ("Velocity chain gain (1: the channels' sensitivities right)",
         with_err(vc.gain, vc.gain_stderr, 4)[0]),
        ("Velocity chain fitted over", f"{vc.band_hz[0]:.1f}-{vc.band_hz[1]:.1f} Hz, floors "
         f"{', '.join(map(str, vc.floors))}, from {', '.join(vc.source_trials)} (their pages "
         "show the measured response)"),
    ]  # fmt: skip


def fit_rows(model: IdentifiedModel) -> list[tuple[str, str]]:
    """The fits' reduced chi-square and Birge ratio (the factor on their errors)."""
    rows = []
    for name, what in (("identify_structure", "Structure"), ("identify_actuator", "Actuator"),
                       ("identify_velocity_chain", "Velocity chain")):  # fmt: skip
        st = find_step(model.steps, name)
        chi2 = None if st is None else st.params.get("reduced_chi2")
        if st is None or not isinstance(chi2, int | float):
            continue
        birge = st.params.get("birge_ratio")
        text = f"{float(chi2):.3g}"
        if isinstance(birge, int | float):
            text += f" (errors × {float(birge):.3g})"
        rows.append((f"{what} fit reduced chi-square", text))
    return rows


_AGREEMENT_LABELS = {
    "peak_rel_disp_cm": "displacement",
    "peak_abs_acc_g": "acceleration",
    "peak_control_force_kN": "control force",
}


def agreement_rows(propagated: Mapping[str, Any] | None) -> list[tuple[str, str]]:
    """The exp-vs-sim agreement the model's uncertainty leads one to expect
    (:func:`pipeline.compare.propagated_uncertainty`): per peak the median and largest
    half-width of the simulated values' intervals, in %, and how many experiment values
    fall inside their interval."""
    if not propagated or not propagated.get("n_draws"):
        return []
    rows = [
        (
            "Uncertainty carried into Table 1",
            f"{propagated['n_draws']} models drawn from the parameters' covariance (seed "
            f"{propagated['seed']}); interval: {propagated['interval']}",
        )
    ]
    inside = propagated.get("exp_in_sim_interval", {})
    for key, label in _AGREEMENT_LABELS.items():
        a = propagated["expected_agreement"].get(key, {})
        if not a.get("n_cells"):
            continue
        n_in = inside.get(key, {})
        rows.append(
            (
                f"Expected exp-vs-sim agreement, peak {label}",
                f"± {a['median_half_width_pct']:.2g} % (median), ± {a['max_half_width_pct']:.2g} %"
                f" (largest) over {a['n_cells']} simulated values; the experiment inside the "
                f"interval in {n_in.get('inside', 0)} of "
                f"{n_in.get('inside', 0) + n_in.get('outside', 0)}",
            )
        )
    return rows


def model_context(
    model: IdentifiedModel | None,
    propagated: Mapping[str, Any] | None = None,
    *,
    plots: bool = True,
) -> dict[str, Any] | None:
    """The identified model as texts: per-mode and per-story rows, scalar rows (with
    the agreement the model's uncertainty leads one to expect, :func:`agreement_rows`,
    from ``propagated``), and the residual-spectrum plot (an interactive plot's HTML,
    empty without a fit to show or with ``plots`` off)."""
    if model is None:
        return None
    se = model.stderr
    n = len(np.atleast_1d(model.frequencies_hz))
    per_index = [
        (
            "Natural frequency (Hz), as tested",
            with_err(model.frequencies_hz, se.get("frequencies_hz"), 3),
        ),
        (
            "Damping ratio (%), as tested",
            with_err(model.damping_ratios, se.get("damping_ratios"), 2, 100.0, "unresolved"),
        ),
        (
            "Story stiffness, frame alone (kN/m)",
            with_err(model.story_stiffness_N_per_m, se.get("story_stiffness_N_per_m"), 1, 1e-3),
        ),
        ("Floor mass (kg)", with_err(model.masses_kg, se.get("masses_kg"), 1)),
        *(
            []
            if model.weighed_masses_kg is None
            else [("Floor mass as weighed (kg)", with_err(model.weighed_masses_kg, None, 1))]
        ),
    ]
    scalars = [
        (
            "Tendon horizontal stiffness n k_c cos²θ (kN/m)",
            with_err(
                model.tendon_horizontal_stiffness_N_per_m,
                se.get("tendon_horizontal_stiffness_N_per_m"),
                1,
                1e-3,
            )[0],
        ),
        *(
            []
            if model.locked_brace_stiffness_N_per_m is None
            else [
                (
                    "Locked brace, as the structure feels it (kN/m): tendons in series with "
                    "the actuator's compliance",
                    with_err(
                        model.locked_brace_stiffness_N_per_m,
                        se.get("locked_brace_stiffness_N_per_m"),
                        1,
                        1e-3,
                    )[0],
                )
            ]
        ),
        *mass_scale_rows(model),
        *actuator_rows(model),
        *velocity_chain_rows(model),
        *structure_model_rows(model),
        *fit_rows(model),
        *agreement_rows(propagated),
        ("Control floor", str(model.control_floor)),
        ("Identified from", ", ".join(model.source_trials)),
    ]
    spec = interactive.residual_spectrum_figure(model.residual_spectrum) if plots else None
    figure = interactive.plot_block(spec, "model-residual-figure", "frequency")
    return {"n": n, "per_index": per_index, "scalars": scalars, "residual_figure": figure}
