"""``shaketable import``: a DAQ's files -> the lab's raw format, trial by trial, from a
channel map in TOML (docs/import.md).

- :mod:`~pipeline.importers.channel_map`: the map, validated
  (:func:`load_channel_map`; :class:`~pipeline.config.ConfigError` names the map
  file, the table and the key; the records and channel metadata pass the ingest's own
  checks before any file is read);
- :mod:`~pipeline.importers.readers`: CSV/TSV (:mod:`~pipeline.importers.csv_text`
  and pandas), NI TDMS (npTDMS, ``wf_start_time`` honoured), MATLAB .mat v5 (scipy.io)
  and v7.3 (h5py), plain HDF5 (h5py), Parquet (pandas): named arrays and the time base
  the file states;
- :mod:`~pipeline.importers.calibration` (calibration sheets, an earlier raw day's),
  :mod:`~pipeline.importers.names` (raw channel names), :mod:`~pipeline.importers.
  templates` (``{trial}`` file names, ``TODO`` markers);
- :mod:`~pipeline.importers.draft`: ``import --init``, a map drafted from the files;
- :mod:`~pipeline.importers.convert`: arrays -> the raw file's blocks
  (:func:`import_trial`, :func:`select_trials`); :class:`SourceError` names the
  source file, the channel and the map key.

The importer writes raw files; it never reads or writes anything else of a day, and
it does not depend on the virtual lab.
"""

from __future__ import annotations

from pipeline.importers.channel_map import ChannelMap, TrialSpec, load_channel_map
from pipeline.importers.convert import ImportedTrial, import_trial, select_trials
from pipeline.importers.errors import SourceError

__all__ = [
    "ChannelMap",
    "ImportedTrial",
    "SourceError",
    "TrialSpec",
    "import_trial",
    "load_channel_map",
    "select_trials",
]
