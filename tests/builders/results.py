"""Synthetic :class:`~pipeline.data.DayReportInput` objects with analytically known answers.

Every signal is a 1 Hz sine sampled at 200 Hz over exactly four periods after the
start (t in [0, 4) s), so peaks are hit exactly on a sample and RMS values are exactly
peak / sqrt(2). Before the start (t < 0) every signal holds ``PRE_START_FACTOR`` times
its amplitude: a statistic that counts the pre-start samples is visibly wrong.

The simulation of a trial is ``sim_factor * A * sin(2 pi f t + sim_phase_rad)`` on its
own time base (``sim_fs_hz``, a multiple of the DAQ rate so the experiment's samples
are also simulation samples). With ``sim_phase_rad == 0`` the normalised errors are
``J_rms = J_peak = |sim_factor - 1|``; with ``sim_factor == 1`` and phase ``phi`` they
are ``2 sin(phi / 2)`` (for ``phi = pi / 10`` the peaks of both the simulated sine and
the difference fall on samples).
"""

from __future__ import annotations

import base64
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from html.parser import HTMLParser

import numpy as np

from pipeline.data import (
    G_M_S2,
    ActuatorModel,
    ControllerMeta,
    DayReportInput,
    FrequencyResponse,
    IdentifiedModel,
    Kinematics,
    QualityFlag,
    SimulationResult,
    TrialFlags,
    TrialMeta,
    TrialOutcome,
    TrialResult,
)

FS_HZ = 200.0
F_HZ = 1.0
T_PRE_S = 1.0
T_POST_S = 4.0
PRE_START_FACTOR = 10.0
N_STORIES = 3

SCRIPT = (
    "<script>document.title='PWNED';document.body.insertAdjacentHTML('beforeend',"
    "'<p id=\"pwned\">pwned</p>')</script>"
)
TRICKY_EXCITATION = "Northridge <b>Sylmar</b> & 50% #1_x {y} ~z^"


@dataclass(frozen=True)
class TrialSpec:
    """One synthetic trial: its metadata and the amplitudes of its sines."""

    stem: str
    trial_id: str
    law: str
    excitation: str
    scale: float
    disp_cm: tuple[float, ...]
    acc_g: tuple[float, ...]
    force_kN: float
    order: int | None = None
    kind: str = "earthquake"
    sim_factor: float = 1.1
    sim_phase_rad: float = 0.0
    sim_fs_hz: float = FS_HZ
    simulate: bool = True
    name: str = ""
    notes: str = ""
    operator: str = "A. Operator"
    status: str = "processed"
    error: str = ""
    flags: tuple[QualityFlag, ...] = ()
    frf: bool = False
    #: the controller record's ``command_formulation``: the paper's (the committed
    #: day's; a zero law is the uncontrolled structure, Table 1 has no law-zero rows),
    #: or ``brace_cancelling`` (the law-zero reference rows of pipeline.compare.law_zero)
    command_formulation: str = "paper"
    repeat_of: str = ""
    repeat_index: int | None = None


def _time(fs_hz: float) -> np.ndarray:
    n_pre = round(T_PRE_S * fs_hz)
    n_post = round(T_POST_S * fs_hz)
    return np.arange(-n_pre, n_post, dtype=float) / fs_hz


def _sines(t: np.ndarray, amps: Sequence[float], factor: float, phase: float) -> np.ndarray:
    a = np.asarray(amps, dtype=float) * factor
    out = a[None, :] * np.sin(2.0 * np.pi * F_HZ * t[:, None] + phase)
    out[t < 0] = PRE_START_FACTOR * a
    return out


def _signals(
    spec: TrialSpec, fs_hz: float, factor: float, phase: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = _time(fs_hz)
    disp_m = _sines(t, [d / 100.0 for d in spec.disp_cm], factor, phase)
    acc = _sines(t, [a * G_M_S2 for a in spec.acc_g], factor, phase)
    force = _sines(t, [spec.force_kN * 1000.0], factor, phase)[:, 0]
    return t, disp_m, acc, force


def make_kinematics(spec: TrialSpec) -> Kinematics:
    t, disp, acc, force = _signals(spec, FS_HZ, 1.0, 0.0)
    vel = np.gradient(disp, t, axis=0)
    return Kinematics(
        stem=spec.stem,
        t_s=t,
        rel_disp_m=disp,
        rel_vel_m_s=vel,
        abs_acc_m_s2=acc,
        control_force_N=force,
        base_acc_m_s2=0.1 * G_M_S2 * np.sin(2 * np.pi * F_HZ * t),
        velocity_estimates_m_s={"kalman_smoothed": vel},
    )


def make_simulation(spec: TrialSpec, feedback: str = "sensor_model") -> SimulationResult:
    t, disp, acc, force = _signals(spec, spec.sim_fs_hz, spec.sim_factor, spec.sim_phase_rad)
    return SimulationResult(
        t_s=t,
        rel_disp_m=disp,
        rel_vel_m_s=np.gradient(disp, t, axis=0),
        abs_acc_m_s2=acc,
        control_force_N=force,
        stem=spec.stem,
        feedback=feedback,
    )


def make_frf(n_out: int = N_STORIES) -> FrequencyResponse:
    rng = np.random.default_rng(1234)
    f = np.linspace(0.5, 20.0, 120)
    s = 2j * np.pi * f
    model = np.empty((f.size, n_out), dtype=complex)
    for j in range(n_out):
        wn = 2 * np.pi * (3.0 + 4.0 * j)
        model[:, j] = wn**2 / (s**2 + 2 * 0.01 * wn * s + wn**2)
    noise = 1 + 0.02 * (rng.standard_normal(model.shape) + 1j * rng.standard_normal(model.shape))
    return FrequencyResponse(
        label="table acceleration to floor acceleration",
        f_hz=f,
        measured=model * noise,
        input_name="base_acc",
        output_names=tuple(f"floor{j + 1}_acc" for j in range(n_out)),
        model=model,
        coherence=np.clip(0.95 + 0.01 * rng.standard_normal(f.size), 0, 1),
    )


def make_trial_result(spec: TrialSpec, feedback: str = "sensor_model") -> TrialResult:
    outcome = TrialOutcome(
        stem=spec.stem,
        file=f"{spec.stem}.mcap",
        trial_id=spec.trial_id,
        kind=spec.kind,
        law=spec.law,
        status=spec.status,
        flags=TrialFlags(spec.flags),
        error=spec.error,
    )
    meta = TrialMeta(
        format_version="1.0",
        trial_id=spec.trial_id,
        sequence=0,
        name=spec.name or spec.stem,
        started_at="2026-12-12T10:00:00Z",
        kind=spec.kind,
        excitation=spec.excitation,
        excitation_scale=spec.scale,
        control_law=spec.law,
        operator=spec.operator,
        notes=spec.notes,
        repeat_of=spec.repeat_of,
        repeat_index=spec.repeat_index,
    )
    if spec.status != "processed":
        return TrialResult(outcome=outcome, meta=meta)
    controller = ControllerMeta(
        law=spec.law,
        sample_rate_hz=500.0,
        delay_samples=1,
        u_max_N=spec.force_kN * 1000.0,
        order=spec.order,
        extra={"command_formulation": spec.command_formulation},
    )
    return TrialResult(
        outcome=outcome,
        meta=meta,
        controller=controller,
        kinematics=make_kinematics(spec),
        simulation=make_simulation(spec, feedback) if spec.simulate else None,
        frf=(make_frf(),) if spec.frf else (),
    )


def with_flags(result: TrialResult, *flags: QualityFlag) -> TrialResult:
    """``result`` with more quality flags (on its outcome, after its own)."""
    outcome = replace(result.outcome, flags=result.outcome.flags.merged(flags))
    return replace(result, outcome=outcome)


EL = "El Centro 1940 N-S"

DEFAULT_SPECS: tuple[TrialSpec, ...] = (
    TrialSpec(
        stem="2026-12-12_01_wn",
        trial_id="T01",
        law="none",
        kind="identification",
        excitation="white noise",
        scale=1.0,
        disp_cm=(0.1, 0.2, 0.3),
        acc_g=(0.05, 0.06, 0.07),
        force_kN=0.2,
        frf=True,
    ),
    TrialSpec(
        stem="2026-12-12_02_el_none",
        trial_id="T02",
        law="none",
        excitation=EL,
        scale=0.25,
        disp_cm=(0.5, 1.0, 2.0),
        acc_g=(0.2, 0.3, 0.4),
        force_kN=0.5,
        sim_factor=1.1,
    ),
    TrialSpec(
        stem="2026-12-12_03_el_lqr",
        trial_id="T03",
        law="lqr",
        excitation=EL,
        scale=0.25,
        disp_cm=(0.3, 0.6, 1.2),
        acc_g=(0.15, 0.2, 0.3),
        force_kN=1.0,
        sim_factor=1.0,
        sim_phase_rad=np.pi / 10,
        flags=(QualityFlag("lost_blocks", "/daq/floor2_vel", 4.0, 4.3),),
    ),
    TrialSpec(
        stem="2026-12-12_04_el_mbb1",
        trial_id="T04",
        law="modified_bang_bang",
        order=1,
        excitation=EL,
        scale=0.25,
        disp_cm=(0.25, 0.5, 1.0),
        acc_g=(0.16, 0.2, 0.24),
        force_kN=1.02,
        sim_factor=1.1,
        name="../../x",
        notes=SCRIPT,
        operator="O'Brien & <Co>",
    ),
    TrialSpec(
        stem="2026-12-12_05_el_mbb3",
        trial_id="T05",
        law="modified_bang_bang",
        order=3,
        excitation=EL,
        scale=0.25,
        disp_cm=(0.2, 0.4, 0.8),
        acc_g=(0.18, 0.19, 0.2),
        force_kN=1.05,
        sim_factor=0.9,
        sim_fs_hz=400.0,
        name=SCRIPT,
    ),
    TrialSpec(
        stem="2026-12-12_06_nr_none",
        trial_id="T06",
        law="none",
        excitation=TRICKY_EXCITATION,
        scale=0.5,
        disp_cm=(0.4, 0.8, 1.6),
        acc_g=(0.25, 0.35, 0.5),
        force_kN=0.4,
        sim_factor=1.05,
    ),
    TrialSpec(
        stem="2026-12-12_07_nr_lqr",
        trial_id="T07",
        law="lqr",
        excitation=TRICKY_EXCITATION,
        scale=0.5,
        disp_cm=(0.3, 0.5, 0.8),
        acc_g=(0.2, 0.25, 0.3),
        force_kN=0.9,
        sim_factor=1.05,
    ),
    TrialSpec(
        stem="2026-12-12_08_nr_lqr_quarter",
        trial_id="T08",
        law="lqr",
        excitation=TRICKY_EXCITATION,
        scale=0.25,
        disp_cm=(0.1, 0.2, 0.3),
        acc_g=(0.1, 0.1, 0.1),
        force_kN=0.5,
        simulate=False,
    ),
    TrialSpec(
        stem="2026-12-12_09_broken",
        trial_id="T09",
        law="lqr",
        excitation=EL,
        scale=0.25,
        disp_cm=(0.1, 0.2, 0.3),
        acc_g=(0.1, 0.1, 0.1),
        force_kN=0.5,
        status="failed",
        error="decode_error: <bad> chunk CRC in /daq/floor1_disp",
    ),
)


def make_model(n: int = N_STORIES) -> IdentifiedModel:
    return IdentifiedModel(
        masses_kg=np.full(n, 981.0),
        story_stiffness_N_per_m=np.array([1307e3, 910e3, 1345e3])[:n],
        tendon_horizontal_stiffness_N_per_m=573e3,
        damping_C=np.eye(n) * 100.0,
        frequencies_hz=np.array([3.1, 8.9, 13.2])[:n],
        damping_ratios=np.array([0.008, 0.007, 0.006])[:n],
        mode_shapes=np.eye(n),
        actuator=ActuatorModel(
            bandwidth_hz=18.5, delay_s=0.004, bandwidth_hz_stderr=0.3, delay_s_stderr=0.0002
        ),
        stderr={"frequencies_hz": np.array([0.01, 0.02, 0.03])[:n]},
        source_trials=("T01",),
    )


@dataclass(frozen=True)
class SyntheticDay:
    day: DayReportInput
    specs: dict[str, TrialSpec] = field(default_factory=dict)


def make_day_input(
    specs: Sequence[TrialSpec] = DEFAULT_SPECS,
    *,
    validation: bool = True,
    feedback: str = "sensor_model",
) -> SyntheticDay:
    """A synthetic day of trials (default :data:`DEFAULT_SPECS`)."""
    trials = tuple(make_trial_result(s, feedback) for s in specs)
    val = (
        {
            "reconstruction": {
                "T02": {"disp_rms_err_pct": 1.25, "vel_rms_err_pct": 2.5},
                "T03": {"disp_rms_err_pct": 1.5, "vel_rms_err_pct": 3.0},
            },
            "identification": {
                "frequencies_hz": {
                    "true": [3.12, 8.95, 13.1],
                    "identified": [3.1, 8.9, 13.2],
                },
                "note": "<i>truth</i> from the virtual lab",
            },
        }
        if validation
        else {}
    )
    day = DayReportInput(
        day="2026-12-12",
        trials=trials,
        model=make_model(),
        validation=val,
        provenance={
            "code_version": "0.1.0+g1234abc",
            "config_hash": "sha256:" + "ab" * 32,
            "input_files": {f"{s.stem}.mcap": "cd" * 32 for s in specs},
        },
        settings={"feedback": feedback, "rerun_exaggeration": 50.0},
    )
    return SyntheticDay(day=day, specs={s.stem: s for s in specs})


def with_specs(*changes: tuple[str, dict[str, object]]) -> tuple[TrialSpec, ...]:
    """:data:`DEFAULT_SPECS` with some fields of some trials replaced (by stem)."""
    by_stem = dict(changes)
    return tuple(
        replace(s, **by_stem[s.stem]) if s.stem in by_stem else s  # type: ignore[arg-type]
        for s in DEFAULT_SPECS
    )


class TableParser(HTMLParser):
    """Collects every ``<table>`` (nested ones too) as rows of cells: (text, attributes).

    A cell's text includes the text of tables nested in it, whitespace collapsed.
    """

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tables: list[dict[str, object]] = []
        # per open table: [table, current row or None, current cell parts or None, attrs]
        self._stack: list[list[object]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: (v or "") for k, v in attrs}
        if tag == "table":
            t: dict[str, object] = {"id": a.get("id", ""), "rows": []}
            self.tables.append(t)
            self._stack.append([t, None, None, {}])
        elif not self._stack:
            return
        elif tag == "tr":
            self._stack[-1][1] = []
        elif tag in ("td", "th") and self._stack[-1][1] is not None:
            self._stack[-1][2] = []
            self._stack[-1][3] = a

    def handle_endtag(self, tag: str) -> None:
        if not self._stack:
            return
        top = self._stack[-1]
        if tag in ("td", "th") and top[2] is not None and top[1] is not None:
            parts = top[2]
            assert isinstance(parts, list) and isinstance(top[1], list)
            top[1].append((" ".join("".join(parts).split()), top[3]))
            top[2] = None
        elif tag == "tr" and top[1] is not None:
            rows = top[0]["rows"]  # type: ignore[index]
            rows.append(top[1])
            top[1] = None
        elif tag == "table":
            self._stack.pop()

    def handle_data(self, data: str) -> None:
        for frame in self._stack:
            if frame[2] is not None:
                parts = frame[2]
                assert isinstance(parts, list)
                parts.append(data)


def parse_tables(html: str) -> dict[str, list[list[tuple[str, dict[str, str]]]]]:
    """Tables of an HTML document by ``id`` (tables without an id are skipped)."""
    p = TableParser()
    p.feed(html)
    out: dict[str, list[list[tuple[str, dict[str, str]]]]] = {}
    for t in p.tables:
        if t["id"]:
            rows = t["rows"]
            assert isinstance(rows, list)
            out[str(t["id"])] = rows
    return out


# ------------------------------------------------------------------ interactive plots

#: The script tags a page may hold: the report folder's two scripts, and plot data.
_SCRIPT_TAG = re.compile(r"<script\b([^>]*)>", re.I)
_ASSET_SRC = re.compile(r'^ src="(\.\./)?assets/(plotly-[0-9.]+\.min|plots-[0-9a-f]{12})\.js"$')
_DATA_BLOCK = ' type="application/json" class="plot-data" data-for="'


def page_scripts(html: str) -> list[str]:
    """The attributes of every ``<script>`` tag of a page, each checked to be one of the
    report folder's two scripts (``assets/plotly-*.min.js``, ``assets/plots-*.js``) or a
    plot's JSON data block: anything else fails."""
    tags = _SCRIPT_TAG.findall(html)
    for attrs in tags:
        assert _ASSET_SRC.match(attrs) or attrs.startswith(_DATA_BLOCK), attrs
    return tags


def _decode(v: object) -> object:
    if isinstance(v, dict):
        if set(v) == {"f4"}:
            return np.frombuffer(base64.b64decode(v["f4"]), dtype="<f4")
        return {k: _decode(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_decode(x) for x in v]
    return v


def page_plots(html: str) -> dict[str, dict]:
    """The figures of a page's plots by plot id, arrays decoded (float32 numpy)."""
    blocks = re.findall(r'class="plot-data" data-for="([^"]+)">(.*?)</script>', html, re.S)
    return {pid: _decode(json.loads(blob)) for pid, blob in blocks}  # type: ignore[misc]
