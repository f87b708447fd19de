"""Compare stage: peak tables, reductions and experiment-versus-simulation errors.

Every number the report shows (HTML, CSV, LaTeX) comes from the DataFrames built here;
the report only formats them. Statistics are over the response window (``t >= 0``,
:func:`pipeline.response.response_samples`), non-finite samples left out:

* peak relative displacement (cm) and absolute acceleration (g) per floor, peak control
  force (kN) on the control floor's rows only (the paper's Table 1), and RMS values;
* reduction (%) = ``(r_ref - r) / r_ref * 100``, ``r_ref`` the same peak of the
  uncontrolled trials of the same excitation, scale and source, averaged over their
  repeat group (:func:`~pipeline.compare.peaks.reference_group`; its first trial is
  :func:`find_reference`'s);
* repeats (:mod:`pipeline.compare.repeats`): Table 1's row of a repeat group is the mean
  over its trials with their sample standard deviations;
* experiment-versus-simulation difference (%) = ``(sim - exp) / exp * 100``, and the
  benchmark's normalised errors ``J_rms``, ``J_peak``
  (:func:`pipeline.response.j_rms_and_peak`).

**Marks** (:mod:`pipeline.compare.marks`, docs/outputs.md "Marks in Table 1"): a cell
computed from flagged data carries the flag's kind in ``table1.csv``'s ``flags``
column; a cell the data cannot support is NaN with a ``no_data`` mark and its reason.
docs/architecture.md lists the modules.
"""

from pipeline.compare.advantage_over_lqr import ADVANTAGE_COLUMNS, modified_law_advantage
from pipeline.compare.benchmark_criteria import CRITERIA, CRITERIA_COLUMNS, benchmark_criteria
from pipeline.compare.equal_rms import start_equal_rms
from pipeline.compare.law_zero import (
    LAW_ZERO,
    LAW_ZERO_COLUMNS,
    law_zero_comparison,
    with_sign_marks,
)
from pipeline.compare.margin_cost import MARGIN_COST_COLUMNS, margin_design_cost, start_margin_cost
from pipeline.compare.marks import (
    PEAK_COLUMNS,
    VALUE_COLUMNS,
    CellMark,
    acc_feeds_disp,
    flag_cells,
    table1_marks,
    topic_cells,
)
from pipeline.compare.order_trend import ORDER_TREND_COLUMNS, day_order_trend, reduction_by_order
from pipeline.compare.peaks import (
    TABLE1_COLUMNS,
    TABLE1_INTERVAL_COLUMNS,
    find_reference,
    normalised_errors,
)
from pipeline.compare.repeats import REPEAT_COLUMNS, repeat_marks, table1_groups
from pipeline.compare.tables import (
    ERRORS_COLUMNS,
    day_law_advantage,
    errors_table,
    peaks_table,
    propagated_uncertainty,
    table1,
)

__all__ = [
    "ADVANTAGE_COLUMNS",
    "CRITERIA",
    "CRITERIA_COLUMNS",
    "ERRORS_COLUMNS",
    "LAW_ZERO",
    "LAW_ZERO_COLUMNS",
    "MARGIN_COST_COLUMNS",
    "ORDER_TREND_COLUMNS",
    "PEAK_COLUMNS",
    "REPEAT_COLUMNS",
    "TABLE1_COLUMNS",
    "TABLE1_INTERVAL_COLUMNS",
    "VALUE_COLUMNS",
    "CellMark",
    "acc_feeds_disp",
    "benchmark_criteria",
    "day_law_advantage",
    "day_order_trend",
    "errors_table",
    "find_reference",
    "flag_cells",
    "law_zero_comparison",
    "margin_design_cost",
    "modified_law_advantage",
    "normalised_errors",
    "peaks_table",
    "propagated_uncertainty",
    "reduction_by_order",
    "repeat_marks",
    "start_equal_rms",
    "start_margin_cost",
    "table1",
    "table1_groups",
    "table1_marks",
    "topic_cells",
    "with_sign_marks",
]
