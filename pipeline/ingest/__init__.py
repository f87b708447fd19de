"""Ingest: one raw trial file (``docs/raw-format.md``) -> :class:`~pipeline.data.Trial`.

The file is read once, read-only, and hashed; its MCAP records are walked by hand so a
damaged file keeps what is readable; the sample blocks are decoded, placed on each
topic's grid, converted to SI and brought onto the DAQ base grid; the metadata is
parsed and validated. The rules, each flag and each error are those of
docs/raw-format.md, "How the ingest reads it" (docs/faults.md: every crafted fault).
Errors that make a file unusable raise :class:`IngestError` (a :class:`ValueError`)
naming the file and what is wrong; data-quality problems become
:class:`~pipeline.data.QualityFlag` s on the trial. :func:`read_day` reads every file
of a day, one bad file never stopping the others.

Modules, in the order data flows: :mod:`.errors` (:class:`IngestError`),
:mod:`.framing` (MCAP records and chunks), :mod:`.decode` (sample blocks and events),
:mod:`.metadata` (trial, rig, controller and channel records), :mod:`.placement` (a
topic's blocks on its grid), :mod:`.assemble` (one topic in SI, saturation),
:mod:`.timebase` (time zero and the DAQ base grid), :mod:`.trial` (:func:`read_trial`,
the phases in sequence), :mod:`.day` (:func:`read_day`, :func:`check_day`,
:func:`day_files`) and :mod:`.table` (the day table ``shaketable inspect`` prints).
"""

from __future__ import annotations

from pipeline.ingest.assemble import CLIP_FRACTION
from pipeline.ingest.day import check_day, day_files, read_day
from pipeline.ingest.decode import decode_sample_block_pb
from pipeline.ingest.errors import IngestError
from pipeline.ingest.table import format_day_table
from pipeline.ingest.trial import read_trial

__all__ = [
    "CLIP_FRACTION",
    "IngestError",
    "check_day",
    "day_files",
    "decode_sample_block_pb",
    "format_day_table",
    "read_day",
    "read_trial",
]
