"""The project's file contracts, one module each, shared by whoever writes and reads them.

* :mod:`pipeline.formats.raw` - the lab's raw MCAP format (docs/raw-format.md): written by
  the virtual lab and ``shaketable import``, read by ingest;
* :mod:`pipeline.formats.outputs` - a processed day's tables and ``summary.json`` blocks
  (docs/outputs.md): written by the run, read by users, scripts and the sweep;
* :mod:`pipeline.formats.truth` - a virtual-lab day's ``truth/`` folder
  (docs/virtual-lab.md): written by the virtual lab, read only by validation.
"""
