"""The paper study's own config (``configs/paper.toml``): every assumption of the study.

The study is its own command (``shaketable paper``), not a pipeline stage, so its config
classes live here; they load through :func:`pipeline.config.from_dict` and fail with
:class:`pipeline.config.ConfigError` like every stage config.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from pipeline.config import ConfigError, from_dict
from pipeline.physics.simulate import DigitalController
from pipeline.physics.structure import Tendons

__all__ = [
    "DEFAULT_CONFIG",
    "ControllerConfig",
    "DesignConfig",
    "Fig1Config",
    "ForceConfig",
    "OptimalConfig",
    "PaperConfig",
    "PlotConfig",
    "RecordConfig",
    "SensitivityConfig",
    "StructureConfig",
    "load_paper_config",
]

DEFAULT_CONFIG = Path("configs/paper.toml")


@dataclass(frozen=True)
class StructureConfig:
    """The SDOF structure: mass (kg), natural frequency (Hz), damping ratio."""

    mass_kg: float = 2942.0
    frequency_hz: float = 4.1
    damping_ratio: float = 0.0262


@dataclass(frozen=True)
class ForceConfig:
    """How the paper's force values map onto the horizontal control force u.

    ``tendon_force``: the paper's value is the force in each of the ``n_tendons``
    tendons, so ``u = n cos(theta) F`` (2 cos 36 deg x 1.59 kN = 2.573 kN);
    ``horizontal``: the paper's value is u itself.
    """

    design_force_kN: float = 1.59
    mapping: Literal["tendon_force", "horizontal"] = "tendon_force"


@dataclass(frozen=True)
class RecordConfig:
    """The ground motion: a ``RECORDS`` key, a scale, and how it meets the sim grid.

    ``resample``: ``linear`` treats the record as piecewise linear between its samples
    (exact with the first-order-hold discretization); ``bandlimited`` resamples it to the
    simulation rate with an anti-aliasing polyphase filter first.
    """

    key: str = "el_centro_chopra"
    scale: float = 2.0 / 3.0
    resample: Literal["linear", "bandlimited"] = "linear"
    duration_s: float | None = None


@dataclass(frozen=True)
class ControllerConfig:
    """Digital controller: rate (Hz), computation delay (samples), plant substeps."""

    rate_hz: float = 1000.0
    delay_samples: int = 0
    substeps: int = 1


@dataclass(frozen=True)
class DesignConfig:
    """Design choices: weight Q, the y^3 coefficient, orders, and the 3/16 comparison."""

    weight: Literal["energy"] = "energy"
    orders: tuple[int, ...] = (1, 2, 3)
    y3_coefficient: float = 1.0 / 16.0
    compare_y3_coefficient: float = 3.0 / 16.0


@dataclass(frozen=True)
class Fig1Config:
    """The reduction-versus-peak-force curves (forces in the ``force.mapping`` convention)."""

    force_min_kN: float = 0.5
    force_max_kN: float = 3.0
    n_points: int = 11


@dataclass(frozen=True)
class SensitivityConfig:
    """Controller timing and record resampling explored beside the chosen assumption."""

    enabled: bool = True
    rates_hz: tuple[float, ...] = (50.0, 100.0, 200.0, 500.0, 1000.0, 5000.0)
    delays_samples: tuple[int, ...] = (0, 1)
    bandlimited_rates_hz: tuple[float, ...] = (1000.0,)


@dataclass(frozen=True)
class OptimalConfig:
    """The offline J-optimal constrained control (Eq. 4-7).

    Solved on a zero-order-hold grid of ``rate_hz`` (a coarser grid than the
    controller's keeps it fast: ~3000 unknowns at 100 Hz); it is accepted only if the
    projected gradient (KKT residual) falls below ``kkt_rtol`` times the largest
    gradient at the start.
    """

    enabled: bool = True
    rate_hz: float = 100.0
    max_iter: int = 20000
    kkt_rtol: float = 1e-5


@dataclass(frozen=True)
class PlotConfig:
    """Time window (s) of the Fig. 2-style history plot."""

    fig2_t0_s: float = 0.0
    fig2_t1_s: float = 12.0


@dataclass(frozen=True)
class PaperConfig:
    """Every assumption of the SDOF study (``configs/paper.toml``)."""

    structure: StructureConfig = field(default_factory=StructureConfig)
    tendons: Tendons = field(default_factory=Tendons)
    force: ForceConfig = field(default_factory=ForceConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    design: DesignConfig = field(default_factory=DesignConfig)
    fig1: Fig1Config = field(default_factory=Fig1Config)
    sensitivity: SensitivityConfig = field(default_factory=SensitivityConfig)
    optimal: OptimalConfig = field(default_factory=OptimalConfig)
    plots: PlotConfig = field(default_factory=PlotConfig)

    def __post_init__(self) -> None:
        s = self.structure
        for name, val in (
            ("structure.mass_kg", s.mass_kg),
            ("structure.frequency_hz", s.frequency_hz),
            ("force.design_force_kN", self.force.design_force_kN),
            ("record.scale", self.record.scale),
        ):
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be finite and > 0, got {val!r}")
        if not 0 <= s.damping_ratio < 1:
            raise ValueError(f"structure.damping_ratio must be in [0, 1), got {s.damping_ratio}")
        bad = [o for o in self.design.orders if not 1 <= o <= 4]
        if bad:
            raise ValueError(f"design.orders must be in 1..4, got {bad[0]}")
        f = self.fig1
        if not 0 < f.force_min_kN < f.force_max_kN or f.n_points < 2:
            raise ValueError(
                "fig1 needs 0 < force_min_kN < force_max_kN and n_points >= 2, got "
                f"{f.force_min_kN}, {f.force_max_kN}, {f.n_points}"
            )
        DigitalController(
            self.controller.rate_hz, self.controller.delay_samples, self.controller.substeps
        )


def load_paper_config(path: str | Path | None) -> PaperConfig:
    """Load and validate the study's TOML config; ``None`` gives the defaults.

    Unknown tables or keys, and values of the wrong type, raise :class:`ConfigError`
    naming the file and key.
    """
    if path is None:
        return PaperConfig()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    try:
        return from_dict(PaperConfig, data, "")
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
