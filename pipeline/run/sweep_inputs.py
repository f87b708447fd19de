"""The sweep's inputs from a raw day: its identified model, measured records and the
controller's command stiffness, velocity chain and command formulation.

Made by the same stage jobs as :func:`pipeline.process_day`, through the same stage
cache, so that a sweep after ``shaketable run`` ingests and identifies nothing again.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.config import PipelineConfig
from pipeline.data import IdentifiedModel
from pipeline.io import sha256_file
from pipeline.physics.control import BRACE_CANCELLING
from pipeline.physics.recorded_controller import (
    DEFAULT_VELOCITY_CHAIN,
    command_formulation,
    velocity_chain,
)
from pipeline.physics.simulate import VelocityChain
from pipeline.response import response_rows
from pipeline.run.cache import StageCache
from pipeline.run.day import duplicate_ids
from pipeline.run.executors import Executor
from pipeline.run.folders import CACHE_DIR, absolute, day_files, stem
from pipeline.run.jobs import identify_model
from pipeline.run.progress import progress_bar
from pipeline.run.reconstruct_identify import DaySetting, ingest_and_reconstruct

log = logging.getLogger(__name__)

__all__ = ["SweepInputs", "day_model_and_records"]


@dataclass(frozen=True)
class SweepInputs:
    """A day's inputs to :func:`pipeline.sweep.run_sweep`: the identified model, the
    measured earthquake records by name, and the rig's controller as the trials
    recorded it: its command stiffness (the nominal k_h it divides by, ``rig`` record)
    and the analog velocity chain it reads
    (:func:`pipeline.physics.recorded_controller.velocity_chain`), and the command
    formulation of its ``controller`` records
    (:func:`pipeline.physics.recorded_controller.command_formulation`)."""

    model: IdentifiedModel
    records: dict[str, Any]
    command_stiffness_N_per_m: float
    velocity_chain: VelocityChain
    command_formulation: str = BRACE_CANCELLING


def day_model_and_records(
    day: Path,
    cfg: PipelineConfig,
    ex: Executor,
    out_dir: Path | None = None,
    *,
    cache_dir: Path | None = None,
) -> SweepInputs:
    """The day's identified model, its measured earthquake records (the uncontrolled
    trials' table acceleration), and the controller's command stiffness (nominal k_h)
    and velocity chain, those of the last trial in name order, and the command
    formulation of the controlled trials' ``controller`` records (:class:`SweepInputs`).

    Uses (and fills) the same stage cache as :func:`pipeline.process_day`:
    ``cache_dir``, by default ``<out_dir>/.cache`` with ``out_dir`` by default
    ``reports/<day>``. The jobs get absolute paths; on a cluster, make ``ex`` with the
    day in ``make_executor(days=...)``, which checks that the workers see it.

    Raises
    ------
    FileNotFoundError
        No ``.mcap`` file in ``day``.
    ValueError
        No identification could be made, no uncontrolled earthquake trial, or the
        controlled trials' records name different command formulations.
    """
    import numpy as np

    from pipeline.physics.ground_motion import GroundMotion

    day = absolute(day)  # the jobs' paths: a worker has a working folder of its own
    files = day_files(day)
    out = out_dir if out_dir is not None else Path("reports") / day.name
    cache = StageCache(absolute(cache_dir if cache_dir is not None else out / CACHE_DIR))
    setting = DaySetting(day, tuple(files), out, cfg, ex, cache, {},
                         progress_bar(False, 0, ""), {stem(p): p for p in files})  # fmt: skip
    recon = ingest_and_reconstruct(setting, {p.name: sha256_file(p) for p in files})
    for failed in recon.failed.values():
        log.warning("%s: left out of the sweep: %s", failed.file, failed.error)
    recon_trials = {  # in the files' order
        stem(p): recon.trials[stem(p)] for p in files if stem(p) not in recon.failed
    }
    dup = duplicate_ids({s: f.trial for s, f in recon_trials.items()})
    recon_trials = {s: f for s, f in recon_trials.items() if s not in dup or dup[s].first}
    model, _, _, _ = identify_model(recon_trials, cfg, cache, recon.keys)
    records: dict[str, Any] = {}
    k_cmd, chain = 0.0, DEFAULT_VELOCITY_CHAIN
    formulations: dict[str, str] = {}  # formulation -> a trial recording it
    for _, f in sorted(recon_trials.items()):
        t = f.trial
        k_cmd = t.rig.tendon_horizontal_stiffness_N_per_m
        chain = velocity_chain(t, cfg.resimulate, model.velocity_chain)
        if t.controller is not None and t.meta.control_law != "none":
            formulations.setdefault(command_formulation(t.controller), t.stem)
        if t.meta.kind == "earthquake" and t.meta.control_law == "none":
            kin = f.kinematics
            assert kin is not None
            keep = response_rows(kin.t_s)
            acc = np.nan_to_num(np.asarray(kin.base_acc_m_s2[keep], np.float64))
            name = f"{t.meta.excitation} x {t.meta.excitation_scale:g}"
            dt = float(np.median(np.diff(kin.t_s[keep])))
            records[name] = GroundMotion(
                name=name, dt_s=dt, acc_m_s2=acc, source=f"measured table acceleration, {t.stem}"
            )
    if not records:
        raise ValueError(f"{day}: no uncontrolled earthquake trial to take a record from")
    if len(formulations) > 1:
        named = ", ".join(f"{v} ({s})" for v, s in formulations.items())
        raise ValueError(f"{day}: the controller records name different command "
                         f"formulations: {named}; the sweep needs one")  # fmt: skip
    formulation = next(iter(formulations), BRACE_CANCELLING)
    return SweepInputs(model, records, k_cmd, chain, formulation)
