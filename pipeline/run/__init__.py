"""Running the stages over a day: one call for a day, every stage cached, in parallel,
nothing lost.

``process_day`` runs ingest and reconstruction per trial (in parallel), identification
for the day, re-simulation, loop health and the Rerun recordings per trial, then the
comparison, the report and (virtual-lab days) the validation against truth. Every
stage output is cached in ``<out>/.cache`` under a key of its inputs' hashes, its
config and the code version (:func:`pipeline.run.cache.code_version`), so a changed
trial re-runs only its own stages; ``<out>/manifest.json``, written last, makes an
unchanged day return at once and a killed run complete on the next
(docs/architecture.md, "Orchestration, caching, robustness", lists the modules).
"""

from pipeline.run.api import DayResult, process_day, process_days

__all__ = ["DayResult", "process_day", "process_days"]
