"""A day of trial files: list them, read them all (one bad file never stopping the
others), and the cross-file checks."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from pipeline.data import FlagKind, QualityFlag, Trial
from pipeline.ingest.errors import IngestError
from pipeline.ingest.trial import read_trial

# the ingest's logger, as before the ingest became a package
log = logging.getLogger("pipeline.ingest")


def check_day(items: Sequence[Trial | IngestError]) -> list[Trial | IngestError]:
    """Cross-file checks of one day: a ``trial_id`` used by two files flags
    ``duplicate_trial_id`` on every one of them, naming the files."""
    files: dict[str, list[str]] = {}
    for it in items:
        if isinstance(it, Trial):
            files.setdefault(it.meta.trial_id, []).append(it.path.name)
    out: list[Trial | IngestError] = []
    for it in items:
        if isinstance(it, Trial) and len(files[it.meta.trial_id]) > 1:
            names = files[it.meta.trial_id]
            flag = QualityFlag(
                FlagKind.DUPLICATE_TRIAL_ID,
                detail=f"trial_id {it.meta.trial_id!r} is used by {', '.join(names)}",
            )
            it = replace(it, flags=(*it.flags, flag))
        out.append(it)
    return out


def day_files(day_dir: Path | str) -> list[Path]:
    """The trial files of a day folder, in name (run) order. A symbolic link out of
    the folder, or to nothing, is listed: :func:`read_trial` refuses it, so it is
    reported, not read."""
    day = Path(day_dir)
    if not day.exists():
        raise FileNotFoundError(f"raw day folder {day} does not exist")
    if not day.is_dir():
        raise NotADirectoryError(f"raw day folder {day} is not a directory")
    return sorted(p for p in day.glob("*.mcap") if p.is_file() or p.is_symlink())


def read_day(
    day_dir: Path | str, *, pre_start_required_s: float = 0.5
) -> list[Trial | IngestError]:
    """Read every ``*.mcap`` of a day folder; a file that fails gives an
    :class:`IngestError` in its place and the others are still read."""
    out: list[Trial | IngestError] = []
    for p in day_files(day_dir):
        try:
            out.append(read_trial(p, pre_start_required_s=pre_start_required_s))
        except IngestError as exc:
            log.warning("%s", exc)
            out.append(exc)
        except OSError as exc:
            out.append(IngestError(p, f"cannot read the file: {exc}"))
        except Exception as exc:  # a bug must not stop the day; keep the traceback
            log.exception("internal error reading %s", p)
            out.append(IngestError(p, f"internal error: {type(exc).__name__}: {exc}"))
    return check_day(out)
