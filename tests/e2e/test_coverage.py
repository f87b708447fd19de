"""The coverage of the stated standard errors (issue 21): ten generated days of the
identification runs alone, 3 and 5 stories, the shear and the frame rig, different
seeds (``pipeline.lab.coverage.DEFAULT_DAYS``), identified by the pipeline and compared
with the truth. Per parameter group at least 90 % of the identified parameters lie
within 2 sigma of truth (unresolved ones, flagged with their reason, apart), and the
issue's accuracy targets hold. ``scripts/stderr_coverage.py`` prints the same table.

The measured table is in docs/virtual-lab.md, "Coverage of the stated errors"."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from pipeline.lab.coverage import (
    DEFAULT_DAYS,
    GROUPS,
    DayCoverage,
    coverage_table,
    format_table,
    run_coverage,
)

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
#: The share of a group's parameters within 2 sigma of truth the issue requires.
MIN_SHARE = 0.90


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> list[DayCoverage]:
    t0 = time.perf_counter()
    out = run_coverage(DEFAULT_DAYS, jobs=2, work_dir=tmp_path_factory.mktemp("coverage"))
    print(f"\n{len(out)} coverage days in {time.perf_counter() - t0:.1f} s")
    print(format_table(coverage_table(out)))
    return out


def test_the_days_span_both_rigs_and_both_heights(results: list[DayCoverage]) -> None:
    assert len(results) >= 10
    kinds = {("frame" in (r.day.rig_kind or "") or "frame" in r.day.schedule,
              len(r.validation["frequencies_hz"]["true"])) for r in results}  # fmt: skip
    assert kinds == {(False, 3), (True, 3), (False, 5), (True, 5)}
    assert len({r.day.seed for r in results}) == len(results)


@pytest.mark.parametrize("group", GROUPS)
def test_share_within_two_sigma(results: list[DayCoverage], group: str) -> None:
    row = next(g for g in coverage_table(results) if g.group == group)
    assert row.n > 0
    assert row.share >= MIN_SHARE, format_table([row])
    for reason in row.unresolved:  # an unresolved parameter says why
        assert "not resolved" in reason and ("record too short" in reason or "Welch" in reason)


def test_accuracy_targets(results: list[DayCoverage]) -> None:
    """Frequencies within 0.5 %, damping within 25 % or flagged unresolved, story
    stiffness within 2 % and delay within 0.5 ms, on both rigs (measured: stiffness
    within 1.15 %, delay within 0.10 ms)."""
    for r in results:
        v = r.validation
        assert v["frequencies_hz"]["max_abs_error_pct"] <= 0.5, r.day.label
        for c in r.checks:
            if c.group == "damping ratios" and c.unresolved is None:
                assert abs(c.error / c.true) <= 0.25, (r.day.label, c)
        assert v["story_stiffness_N_per_m"]["max_abs_error_pct"] <= 2.0, r.day.label
        assert abs(v["actuator_delay_s"]["error_ms"]) <= 0.5, r.day.label
        assert math.isfinite(v["actuator_delay_s"]["error_ms"])
