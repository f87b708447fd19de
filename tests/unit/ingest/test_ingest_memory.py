"""The ingest's memory: ``read_trial`` holds little beyond the samples it decodes.

A long run's trial is read topic by topic (the file mapped, not read into memory;
each topic's payloads freed once decoded, its decoded doubles once in SI), and the
trial holds its samples in single precision (``pipeline.data.SAMPLE_DTYPE``). The
peak of the memory traced during the call is then the file's samples as decoded
doubles and the part of the trial converted so far: under 1.75 x the samples in the
raw format's doubles. Measured in bytes allocated (``tracemalloc`` traces NumPy's
allocations), not in time.
"""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np

from pipeline.data import SAMPLE_DTYPE, Trial
from pipeline.ingest import read_trial
from tests.builders.raw_files import write_raw_trial

#: Traced peak of ``read_trial`` per byte of the file's samples as doubles (at 808a215,
#: which held every stage's copies at once: about 4; with the trial in double precision
#: and the same topic-by-topic reading, 1.55).
MAX_PEAK_PER_SAMPLE_BYTE = 1.75
#: The returned trial's arrays per byte of its samples as doubles: single precision
#: (0.5) and the time bases, valid masks and aligned signals.
MAX_TRIAL_PER_SAMPLE_BYTE = 0.75


def _trial_bytes(trial: Trial) -> int:
    """Bytes of the distinct arrays a trial holds (shared arrays counted once)."""
    seen: dict[int, int] = {}

    def add(a: object) -> None:
        if isinstance(a, np.ndarray):
            while isinstance(a.base, np.ndarray):
                a = a.base
            seen[id(a)] = a.nbytes

    add(trial.t_s)
    for a in trial.daq.values():
        add(a)
    for ch in trial.channels.values():
        add(ch.t_s)
        add(ch.values_si)
        add(ch.valid)
    for a in (trial.controller_force_cmd_N, trial.controller_switching, trial.table_drive_m_s2):
        add(a)
    return sum(seen.values())


def test_read_trial_peak_memory_close_to_the_samples(tmp_path: Path) -> None:
    day = tmp_path / "raw" / "2026-12-12"
    day.mkdir(parents=True)
    path = day / "01-long.mcap"
    write_raw_trial(path, duration_s=60.0)
    started = not tracemalloc.is_tracing()
    if started:
        tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        trial = read_trial(path)
        peak = tracemalloc.get_traced_memory()[1] - before
    finally:
        if started:
            tracemalloc.stop()
    # 8 bytes a sample: the raw format's doubles (as benchmarks/bench_long_run.py counts)
    samples = sum(8 * ch.values_si.size for ch in trial.channels.values())
    assert samples > 5e6  # a trial long enough for its arrays to dominate
    assert peak < MAX_PEAK_PER_SAMPLE_BYTE * samples, (
        f"read_trial's traced peak is {peak / 1e6:.1f} MB for a trial of "
        f"{_trial_bytes(trial) / 1e6:.1f} MB ({samples / 1e6:.1f} MB of samples as doubles)"
    )
    assert _trial_bytes(trial) < MAX_TRIAL_PER_SAMPLE_BYTE * samples
    assert all(a.dtype == SAMPLE_DTYPE for a in trial.daq.values())
