"""Compare stage: peak tables, reductions and experiment-versus-simulation errors.

Every number the report shows (HTML, CSV, LaTeX) comes from the DataFrames built here;
the report only formats them. Statistics are over the response window (``t >= 0``,
:func:`pipeline.response.response_samples`), non-finite samples left out:

* peak relative displacement (cm) and absolute acceleration (g) per floor, peak control
  force (kN) on the control floor's rows only (the paper's Table 1), and RMS values;
* reduction (%) = ``(r_ref - r) / r_ref * 100``, ``r_ref`` the same peak of the first
  uncontrolled trial of the same excitation, scale and source (:func:`find_reference`);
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
from pipeline.compare.marks import (
    PEAK_COLUMNS,
    VALUE_COLUMNS,
    CellMark,
    acc_feeds_disp,
    flag_cells,
    table1_marks,
    topic_cells,
)
from pipeline.compare.order_trend import ORDER_TREND_COLUMNS, reduction_by_order
from pipeline.compare.peaks import (
    TABLE1_COLUMNS,
    TABLE1_INTERVAL_COLUMNS,
    find_reference,
    normalised_errors,
)
from pipeline.compare.tables import (
    ERRORS_COLUMNS,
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
    "ORDER_TREND_COLUMNS",
    "PEAK_COLUMNS",
    "TABLE1_COLUMNS",
    "TABLE1_INTERVAL_COLUMNS",
    "VALUE_COLUMNS",
    "CellMark",
    "acc_feeds_disp",
    "benchmark_criteria",
    "errors_table",
    "find_reference",
    "flag_cells",
    "modified_law_advantage",
    "normalised_errors",
    "peaks_table",
    "propagated_uncertainty",
    "reduction_by_order",
    "table1",
    "table1_marks",
    "topic_cells",
]
