"""Report-stage settings."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ReportConfig:
    """Report options.

    ``rerun_exaggeration``: factor on the measured displacement in the Rerun 3D view
    (floors move by ``exaggeration x`` their displacement, stated in the viewer).
    ``rerun``: write the ``.rrd`` recordings. ``plots``: embed plots in the pages.
    ``story_height_m``: drawn story height in the 3D view.
    """

    rerun_exaggeration: float = 20.0
    rerun: bool = True
    plots: bool = True
    story_height_m: float = 0.76

    def __post_init__(self) -> None:
        if not self.rerun_exaggeration > 0:
            raise ValueError(f"rerun_exaggeration must be > 0, got {self.rerun_exaggeration}")
        if not self.story_height_m > 0:
            raise ValueError(f"story_height_m must be > 0, got {self.story_height_m}")
