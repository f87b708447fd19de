r"""The paper's SDOF numerical example (Wu & Soong), reproduced: ``shaketable paper``.

A one-story structure (mass 2.942 t, 4.1 Hz, 2.62 % damping) with an active-tendon
control system (two tendons, 438 kN/m each, at 36 degrees) under El Centro 1940 N-S
scaled by 2/3. The laws -- LQR, Lyapunov bang-bang (Eq. 12) and the modified bang-bang
law of orders 1-3 (Eq. 19) -- are designed at equal peak control force, as in the
paper, and their peak-response reductions against the uncontrolled case are set beside
the paper's (1.59 kN: 40.9/36.5 % LQR, 62.2/48.6 % bang-bang, 57.6/46.7 % modified
3rd order, relative displacement / absolute acceleration).

The paper gives neither Q, R, the controller timing, nor how "1.59 kN" maps onto the
horizontal force; every such assumption is a key of ``configs/paper.toml``
(:class:`PaperConfig`) and is stated in the report. The J-optimal constrained control
(Eq. 4-7) is solved offline as a reference (:func:`optimal_control`).

Outputs (docs/outputs.md, "The paper study"): ``sdof_study.csv``, ``fig1.csv`` and
``index.html`` (interactive plots, their scripts in ``assets/``); beside them
``sdof_variants.csv`` (the 3/16 comparison and the optimal reference),
``sensitivity.csv`` (controller rate, delay, record resampling) and ``study.json``
(designs, assumptions, provenance); with ``--figures FMT`` the static figures in
``figures/``.

Modules: ``config`` (:class:`PaperConfig` and its tables, :func:`load_paper_config`),
``study`` (the SDOF model, equal-peak designs, Fig. 1 curves, sensitivity), ``optimal``
(the offline optimal reference), ``plots`` (the figures: interactive on the page, static
with ``--figures``), ``report`` (:func:`run_paper`: the tables, ``study.json`` and the
page); the command is in :mod:`pipeline.cli`.
"""

from __future__ import annotations

from pipeline.paper.config import DEFAULT_CONFIG, PaperConfig, load_paper_config
from pipeline.paper.report import run_paper
from pipeline.paper.study import StudyResult, run_study

__all__ = [
    "DEFAULT_CONFIG",
    "PaperConfig",
    "StudyResult",
    "load_paper_config",
    "run_paper",
    "run_study",
]
