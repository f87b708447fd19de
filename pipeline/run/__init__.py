"""Running the stages over a day: one call for a day, every stage cached, in parallel,
nothing lost.

``process_day`` runs, for one raw day folder::

    per trial (parallel)   ingest -> reconstruct         key: file name + content hash
                                                              + [ingest], [reconstruct] + code
    day                    identify (identification runs) key: their reconstruction keys
                                                              + [identify] + code
    per trial (parallel)   resimulate -> parquet          key: reconstruction key + model
                                                              key + [resimulate] + code
    per trial (parallel)   Rerun recording                skipped when unchanged
    day                    compare -> report (HTML, CSV, LaTeX, errors.csv, summary.json,
                           day.rrd); validation against truth/ (virtual-lab days only;
                           the only step that reads truth)

"code" is :func:`pipeline.run.cache.code_version` (the package's sources and the
versions of the numerical libraries). Stage outputs live in ``<out>/.cache``; a changed
trial re-runs its own reconstruction and re-simulation (and, for an identification
run, identification and every re-simulation), never the others'.

``<out>/manifest.json`` records the day's keys and every output file written; a run
whose keys match and whose outputs are all as recorded returns at once. A run killed at
any point (SIGKILL included) leaves no manifest, and the next run redoes the day from
the stage cache; cache entries and outputs are written atomically.

A trial that fails at any stage is reported as failed with its reason; the others go
on. Output paths come from the raw files' names, never from metadata text.

Modules:

* :mod:`pipeline.run.api` - :func:`process_day`, :func:`process_days`, :class:`DayResult`
  (light at import: ``import pipeline`` imports it);
* :mod:`pipeline.run.day` - one day's processing as named phases;
* :mod:`pipeline.run.jobs` - the stage jobs (ingest + reconstruct, identify,
  re-simulate, loop health, Rerun recordings) and their cache keys;
* :mod:`pipeline.run.manifest` - ``manifest.json``, the unchanged-day check, stale
  outputs;
* :mod:`pipeline.run.folders` - the raw files of a day, the output folder's rules;
* :mod:`pipeline.run.cache` - the content-addressed stage cache, the code version;
* :mod:`pipeline.run.executors` - serial, local-process and Dask executors;
* :mod:`pipeline.run.progress` - the progress bar;
* :mod:`pipeline.run.sweep_inputs` - the sweep's model and records from a raw day;
"""

from pipeline.run.api import DayResult, process_day, process_days

__all__ = ["DayResult", "process_day", "process_days"]
