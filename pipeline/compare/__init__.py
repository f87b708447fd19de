"""Compare stage: peak tables, reductions and experiment-versus-simulation errors.

Every number the report shows (HTML, CSV, LaTeX) comes from the DataFrames built here;
the report only formats them.

Definitions (all over the trial's own time base, ``t >= 0`` only,
:func:`pipeline.response.response_samples`: the quiet pre-start samples are not part of
the response):

* peak relative displacement (cm) per floor: ``max |x_i(t)|``;
* peak absolute acceleration (g) per floor: ``max |x_i''(t) + x_g''(t)| / g``;
* peak control force (kN): ``max |u(t)|`` of the control force, which acts on the
  control floor (``IdentifiedModel.control_floor``, default 1); it is reported on the
  control floor's rows only (the paper's Table 1 layout) and is NaN on the others;
* RMS values: ``sqrt(mean(s(t)^2))`` over the same samples;
* reduction (%) = ``(r_ref - r) / r_ref * 100``, with ``r_ref`` the same peak of the
  uncontrolled trial (law ``none``, kind ``earthquake``) of the same excitation and
  excitation scale, same source (``exp`` or ``sim``), same floor. When several such
  trials exist the first one (with kinematics) in the day's order is the reference. An
  uncontrolled trial has no reduction (NaN), nor has a trial with no reference;
* experiment-versus-simulation difference (%) = ``(sim - exp) / exp * 100``;
* the normalised time-history errors of the real-time hybrid simulation benchmark, per
  floor and signal ``s`` (displacement, acceleration), with the simulation interpolated
  linearly onto the experiment's time base where the two differ (experiment samples
  outside the simulated time span are left out)::

      J_rms  = RMS(s_sim - s_exp) / RMS(s_exp)
      J_peak = max |s_sim - s_exp| / max |s_exp|

  (:func:`pipeline.response.j_rms_and_peak`, which re-simulation's ``resim_error``
  check uses too).

Non-finite samples (lost data) are left out of every statistic.

**Marks** (:mod:`pipeline.compare.marks`, docs/outputs.md "Marks in Table 1"): a cell
computed from flagged data carries the flag's kind in ``table1.csv``'s ``flags``
column; a cell the data cannot support is NaN with a ``no_data`` mark and its reason.

Modules: :mod:`~pipeline.compare.peaks` (statistics, the trials' order, references,
peaks per trial), :mod:`~pipeline.compare.marks` (which flag marks which cell),
:mod:`~pipeline.compare.tables` (Table 1, the peaks and the error tables),
:mod:`~pipeline.compare.advantage_over_lqr` (the modified laws' advantage over LQR:
their reductions minus LQR's, in points).
"""

from pipeline.compare.advantage_over_lqr import ADVANTAGE_COLUMNS, modified_law_advantage
from pipeline.compare.marks import (
    NO_MARK_KINDS,
    PEAK_COLUMNS,
    REDUCTION_OF,
    VALUE_COLUMNS,
    CellMark,
    acc_feeds_disp,
    flag_cells,
    table1_marks,
    topic_cells,
)
from pipeline.compare.peaks import (
    FLAGS_COLUMN,
    LAW_ORDER,
    SOURCES,
    TABLE1_COLUMNS,
    TABLE1_EXTRA_COLUMNS,
    TABLE1_INTERVAL_COLUMNS,
    SignalStats,
    earthquake_trials,
    find_reference,
    normalised_errors,
    trial_peaks,
)
from pipeline.compare.tables import (
    ERRORS_COLUMNS,
    errors_table,
    peaks_table,
    propagated_uncertainty,
    table1,
    trial_rows,
)

__all__ = [
    "ADVANTAGE_COLUMNS",
    "ERRORS_COLUMNS",
    "FLAGS_COLUMN",
    "LAW_ORDER",
    "NO_MARK_KINDS",
    "PEAK_COLUMNS",
    "REDUCTION_OF",
    "SOURCES",
    "TABLE1_COLUMNS",
    "TABLE1_EXTRA_COLUMNS",
    "TABLE1_INTERVAL_COLUMNS",
    "VALUE_COLUMNS",
    "CellMark",
    "SignalStats",
    "acc_feeds_disp",
    "earthquake_trials",
    "errors_table",
    "find_reference",
    "flag_cells",
    "modified_law_advantage",
    "normalised_errors",
    "peaks_table",
    "propagated_uncertainty",
    "table1",
    "table1_marks",
    "topic_cells",
    "trial_peaks",
    "trial_rows",
]
