"""Errors and exit codes shared by the commands and the stages.

A bottom layer: imports nothing of the package, so any module may raise
:class:`UsageError` (and return the exit codes) without importing :mod:`pipeline.cli`.
Configuration errors are :class:`pipeline.config.ConfigError`.
"""

from __future__ import annotations

__all__ = [
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_TRIALS_FAILED",
    "EXIT_USAGE",
    "OutputWriteFailed",
    "UsageError",
]

EXIT_OK = 0
EXIT_TRIALS_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad input from the user: reported without a traceback, exit code 2."""


class OutputWriteFailed(Exception):
    """The machine, not the data, stopped a run that had begun writing: the disk full or
    over quota, the file system read-only. Reported in one line, exit code 3 (the day
    failed completely); every file written is whole (atomic writes) and the manifest
    still names the last complete run's outputs, so the next run recomputes."""
