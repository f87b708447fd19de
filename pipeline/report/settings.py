"""Report-stage settings (the class lives in :mod:`pipeline.config`)."""

from pipeline.config import ReportConfig

__all__ = ["ReportConfig"]
