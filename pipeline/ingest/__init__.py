"""Ingest: one raw trial file (``docs/raw-format.md``) -> :class:`~pipeline.data.Trial`.

What the ingest does, in order
------------------------------
1. **Read** the file once, read-only, and hash its bytes (``Trial.file_sha256``). The
   MCAP record framing is walked directly (records are parsed with :mod:`mcap.records`,
   chunks are decompressed and CRC-checked here) instead of through
   :func:`mcap.reader.make_reader`, because the readers there cannot serve a damaged
   file: the seeking reader fails on a file without a summary section (it parses the
   cut-off tail as a footer), and both readers stop at the first bad chunk, losing
   the ones after it. Here a file cut off mid-record keeps every record before the
   cut (flag ``cut_off``), and a chunk that fails decompression or its CRC is dropped
   alone (flag ``decode_error`` naming its topics, from the message index records that
   follow it, and its time range) while the other chunks are kept. Channel records
   lost with a bad chunk are recovered from the summary section when there is one.
   A file with no readable record at all raises :class:`IngestError`.
2. **Decode** sample blocks by hand: protobuf ``SampleBlock`` (varints for fields 1-3,
   field 4 packed doubles read with :func:`numpy.frombuffer`; unpacked doubles,
   unknown fields and any field order are accepted), JSON blocks with
   :func:`json.loads`. The encoding is the channel's message encoding.
3. **Assemble** each topic on its own grid (:mod:`~pipeline.ingest.placement`):
   blocks sorted by ``seq``; a seq repeated with identical contents keeps its first
   copy (flag ``duplicate_blocks``), one repeated with different contents loses every
   copy (``conflicting_blocks``); a block at another period, off the grid, or whose
   samples would land on samples already placed (a ``t0_ns`` that jumped) is dropped
   with a ``timing`` flag (seq, time, cause) and never overwrites valid data; missing
   seqs are lost blocks, NaN on the grid (flag ``lost_blocks <topic> at a-b s``); a
   DAQ channel ending a block or more before the others lost its last blocks;
   non-finite samples (``nonfinite``); saturated DAQ samples (``clipped``): with
   ``adc_bits``, the ADC's bottom and top codes (``-range_v``, ``range_v - 1 LSB``),
   without it full scale and runs held at the channel's extreme value
   (:mod:`~pipeline.ingest.assemble`).
   All sample times are integer ns on the lab clock; trial time is
   ``t_s = (t0_ns + i period_ns - start_ns) 1e-9``, the subtraction done in integers.
4. **Convert** DAQ volts to engineering units, ``(volts - offset_v) sensitivity``, then
   to SI with :data:`pipeline.data.UNIT_TO_SI`; controller and table topics are
   already in engineering units (kN, g) and are converted to SI the same way.
5. **Time base**: time zero is the log time of the first ``start`` event (no start
   event: flag ``no_start_event`` and use the first DAQ sample). The DAQ base grid is
   the fastest ``/daq/`` channels' grid (period, and the phase most of them share),
   spanning all of them. A DAQ channel on another grid is brought up onto it (never
   decimated): band-limited when its instants are every k-th base instant, else
   linearly; a :class:`~pipeline.data.ProcessingStep` ``resample_daq_channel`` records
   it (:mod:`~pipeline.ingest.timebase`).
   ``/controller/force_cmd`` (kN -> N) and ``/controller/switching`` are brought onto
   the base grid by zero-order hold: each DAQ instant takes the latest controller
   sample at or before it (the controller holds its output until its next step),
   over the span ``[first sample, last sample + one controller period)``.
   ``/table/drive`` (g -> m/s^2) is linearly interpolated between table samples,
   over ``[first sample, last sample]``. Outside its span (and across its lost
   blocks) a signal is NaN.
6. **Metadata**: ``trial`` (required; ``format_version`` must be "1"), ``rig``
   (required), ``controller`` (required unless ``control_law`` is "none"),
   ``trial_end`` (missing: status ``cut_off``). JSON-valued keys are parsed, unknown
   keys kept in ``extra``, ``u_max_kN`` and ``tendon_stiffness_kN_per_m`` converted to N.
   The required DAQ channels are ``base_disp``, ``base_acc`` and ``floor<i>_acc``
   for every story (a floor may lack its displacement transducer ``floor<i>_disp``).
   A DAQ channel's calibration is validated
   (``range_v`` > 0, ``sensitivity`` non-zero and plausible, ``|offset_v| <= range_v``,
   ``adc_bits``): a bad required channel is an error naming file, channel and key.
7. **Files**: a file cut before any sample is an error saying it is cut off; a
   symbolic link out of its folder is never followed (an error).

Errors that make a file unusable raise :class:`IngestError` (a :class:`ValueError`)
naming the file and what is wrong; data-quality problems become
:class:`~pipeline.data.QualityFlag` s on the trial. :func:`read_day` reads every file
of a day, one bad file never stopping the others.

Modules, in the order data flows
--------------------------------
- :mod:`~pipeline.ingest.errors`: :class:`IngestError`;
- :mod:`~pipeline.ingest.framing`: MCAP records and chunks (step 1);
- :mod:`~pipeline.ingest.decode`: sample blocks and events (step 2);
- :mod:`~pipeline.ingest.metadata`: trial, rig, controller and channel metadata (6);
- :mod:`~pipeline.ingest.placement`: a topic's blocks on its grid (step 3);
- :mod:`~pipeline.ingest.assemble`: one topic on its own grid, in SI, saturation (3, 4);
- :mod:`~pipeline.ingest.timebase`: time zero and the DAQ base grid (step 5);
- :mod:`~pipeline.ingest.trial`: :func:`read_trial`, the phases above in sequence;
- :mod:`~pipeline.ingest.day`: :func:`read_day`, :func:`check_day`, :func:`day_files`;
- :mod:`~pipeline.ingest.table`: the day table that ``shaketable inspect`` prints.
"""

from __future__ import annotations

from pipeline.ingest.assemble import CLIP_FRACTION
from pipeline.ingest.day import check_day, day_files, read_day
from pipeline.ingest.decode import decode_sample_block_pb
from pipeline.ingest.errors import IngestError
from pipeline.ingest.table import format_day_table
from pipeline.ingest.trial import read_trial

__all__ = [
    "CLIP_FRACTION",
    "IngestError",
    "check_day",
    "day_files",
    "decode_sample_block_pb",
    "format_day_table",
    "read_day",
    "read_trial",
]
