"""Helpers of the end-to-end report tests (tests/e2e/test_report.py).

* :func:`rewrite_trial` re-writes one raw trial file with changed ``trial`` metadata:
  every record of the original read back with the mcap package, in file order, and
  written again with :class:`pipeline.formats.raw.RawTrialWriter` (same channels and
  channel metadata, same blocks, seqs and log times, same events, same ``trial_end``);
* :func:`read_rrd_series` reads a Rerun recording back with the SDK's reader, as
  numpy arrays per entity and component;
* :func:`chromium`, :func:`dump_dom` and :func:`screenshot` drive headless Chromium;
* :func:`table1_html_rows` and :func:`table1_tex_rows` take Table 1 out of the report.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from pipeline.formats.raw import (
    ENCODING_PROTOBUF,
    EVENTS_TOPIC,
    META_TRIAL,
    META_TRIAL_END,
    RawTrialWriter,
    sample_block_message_class,
)
from tests.builders.results import parse_tables

CHROMIUM = "/usr/bin/chromium"
INSTALL_CHROMIUM = "apt-get update && apt-get install -y chromium"


# ------------------------------------------------------------------ raw files


#: ``edit_block(topic, seq, values) -> values``: a block's values as written instead.
BlockEdit = Callable[[str, int, np.ndarray], np.ndarray]


#: A pipeline config for tests that check numbers only: no figures, no recordings, and
#: no model draws (Table 1's central values, the errors, loop health and validation do
#: not depend on them; the simulated intervals, ``*_lo``/``*_hi``, are then empty:
#: tests of the intervals use the default config).
NUMBERS_ONLY_CONFIG = "[report]\nrerun = false\nplots = false\n\n[resimulate]\nn_model_draws = 0\n"


def numbers_only_config(folder: Path) -> Path:
    """:data:`NUMBERS_ONLY_CONFIG` written to ``folder/numbers-only.toml``."""
    Path(folder).mkdir(parents=True, exist_ok=True)
    path = Path(folder) / "numbers-only.toml"
    path.write_text(NUMBERS_ONLY_CONFIG, encoding="utf-8")
    return path


def rewrite_trial(
    src: Path,
    dst: Path,
    trial_changes: Mapping[str, str],
    edit_block: BlockEdit | None = None,
) -> dict[str, int]:
    """Copy the raw trial ``src`` to ``dst`` with some ``trial`` metadata values replaced
    and, with ``edit_block``, some blocks' values rewritten (a fault made the way a DAQ
    makes it: the same records, other samples).

    Returns the number of records copied by kind (``metadata``, ``channels``,
    ``blocks``, ``events``) and ``edited``, the blocks whose values changed.
    """
    block_cls = sample_block_message_class()
    counts = {"metadata": 0, "channels": 0, "blocks": 0, "events": 0, "edited": 0}
    with open(src, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None, f"{src}: no summary section"
        metadata = list(reader.iter_metadata())
        messages = list(reader.iter_messages(log_time_order=False))
    names = [m.name for m in metadata]
    assert names.count(META_TRIAL) == 1, f"{src}: metadata records {names}"
    end = [m for m in metadata if m.name == META_TRIAL_END]
    with RawTrialWriter(dst) as w:
        for m in metadata:
            if m.name == META_TRIAL_END:
                continue
            data = dict(m.metadata)
            if m.name == META_TRIAL:
                unknown = set(trial_changes) - set(data)
                assert not unknown, f"{src}: no trial metadata keys {sorted(unknown)}"
                data.update(trial_changes)
            w.add_metadata(m.name, data)
            counts["metadata"] += 1
        for ch in sorted(summary.channels.values(), key=lambda c: c.id):
            if ch.topic == EVENTS_TOPIC:
                continue  # registered by the writer with its first event
            w.add_channel(ch.topic, dict(ch.metadata), encoding=ch.message_encoding)
            counts["channels"] += 1
        for _schema, ch, msg in messages:
            if ch.topic == EVENTS_TOPIC:
                ev = json.loads(msg.data)
                w.write_event(msg.log_time, ev["event"], ev["text"])
                counts["events"] += 1
                continue
            if ch.message_encoding == ENCODING_PROTOBUF:
                b = block_cls.FromString(msg.data)
                t0, period, seq, values = b.t0_ns, b.period_ns, b.seq, np.array(b.values)
            else:
                d = json.loads(msg.data)
                t0, period, seq = d["t0_ns"], d["period_ns"], d["seq"]
                values = np.asarray(d["values"], dtype=float)
            assert msg.log_time == t0, f"{src} {ch.topic}: log time {msg.log_time} != t0 {t0}"
            if edit_block is not None:
                edited = np.asarray(edit_block(ch.topic, int(seq), values), dtype=float)
                assert edited.shape == values.shape, (ch.topic, seq, edited.shape)
                counts["edited"] += int(not np.array_equal(edited, values, equal_nan=True))
                values = edited
            w.write_block(ch.topic, int(t0), int(period), int(seq), values)
            counts["blocks"] += 1
        if end:
            w.end_trial(end[0].metadata["status"], end[0].metadata.get("reason", ""))
            counts["metadata"] += 1
    return counts


def trial_metadata(path: Path) -> dict[str, dict[str, str]]:
    """The metadata records of a raw file by name."""
    with open(path, "rb") as fh:
        return {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}


def day_command_formulation(day: Path) -> str:
    """The command formulation of the day's first controlled trial's ``controller``
    record (the virtual lab writes one formulation a day)."""
    from pipeline.ingest.trial import read_trial, read_trial_meta
    from pipeline.physics.recorded_controller import command_formulation

    for path in sorted(day.glob("*.mcap")):
        meta = read_trial_meta(path)
        if meta is not None and meta.control_law != "none":
            return command_formulation(read_trial(path).controller)
    raise AssertionError(f"{day}: no controlled trial")


# ------------------------------------------------------------------ rrd files


def read_rrd_series(path: Path) -> dict[str, dict[str, tuple[np.ndarray | None, pa.Array]]]:
    """entity -> component -> (times in s, or None for static; the values per row, an
    Arrow array), temporal rows sorted by time."""
    parts: dict[str, dict[str, list[tuple[np.ndarray | None, pa.Array]]]] = {}
    for c in RrdReader(path).stream().to_chunks():
        rb = c.to_record_batch()
        names = rb.schema.names
        t = None
        if "time" in names:
            t = rb.column("time").cast(pa.int64()).to_numpy().astype(float) / 1e9
        for name in names:
            if name in ("time", "rerun.controls.RowId") or name.startswith("log_"):
                continue
            parts.setdefault(c.entity_path, {}).setdefault(name, []).append((t, rb.column(name)))
    out: dict[str, dict[str, tuple[np.ndarray | None, pa.Array]]] = {}
    for entity, comps in parts.items():
        for name, pieces in comps.items():
            temporal = [(t, v) for t, v in pieces if t is not None]
            if not temporal:
                out.setdefault(entity, {})[name] = (None, pa.concat_arrays([v for _, v in pieces]))
                continue
            t = np.concatenate([tt for tt, _ in temporal])
            vals = pa.concat_arrays([v for _, v in temporal])
            order = np.argsort(t, kind="stable")
            out.setdefault(entity, {})[name] = (t[order], vals.take(pa.array(order)))
    return out


def scalar_series(data: Mapping[str, Mapping[str, tuple]], entity: str) -> tuple[np.ndarray, ...]:
    """``(t_s, values)`` of a ``Scalars`` entity with one scalar per row."""
    t, vals = data[entity]["Scalars:scalars"]
    assert t is not None, f"{entity} is static"
    lengths = vals.value_lengths().to_numpy(zero_copy_only=False)
    assert np.all(lengths == 1), f"{entity}: rows with {set(lengths.tolist())} scalars"
    return t, vals.flatten().to_numpy(zero_copy_only=False).astype(float)


def first_points(data: Mapping[str, Mapping[str, tuple]], entity: str, comp: str) -> np.ndarray:
    """The first 3D point of each row of a component (e.g. ``Boxes3D:centers``)."""
    _, vals = data[entity][comp]
    rows = vals.to_pylist()
    return np.array([r[0] for r in rows], dtype=float)


def rerun_cli() -> str:
    """The ``rerun`` CLI of the venv (bundled with rerun-sdk); fails if missing."""
    cand = Path(sys.executable).with_name("rerun")
    if cand.exists():
        return str(cand)
    found = shutil.which("rerun")
    if found is None:
        pytest.fail("the rerun CLI is missing: install rerun-sdk in the venv (.venv/bin/rerun)")
    return found


# ------------------------------------------------------------------ browser


def chromium() -> str:
    exe = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    if exe is None:
        pytest.fail(f"headless Chromium is needed and missing: run `{INSTALL_CHROMIUM}`")
    return exe


def _chromium_cmd(profile: Path) -> list[str]:
    return [
        chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
    ]


def dump_dom(html: Path, profile: Path, fragment: str = "") -> str:
    """The DOM of a page after Chromium loaded it and its scripts ran (the plots drawn:
    up to 20 s of virtual time); ``fragment`` is added to its address (``#t=0,1``)."""
    res = subprocess.run(
        [
            *_chromium_cmd(profile),
            "--virtual-time-budget=20000",
            "--dump-dom",
            html.resolve().as_uri() + fragment,
        ],
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert res.returncode == 0, f"chromium failed ({res.returncode}): {res.stderr[-2000:]}"
    assert "<html" in res.stdout, f"chromium dumped no DOM: {res.stderr[-2000:]}"
    return res.stdout


def screenshot(
    html: Path, png: Path, profile: Path, size: str = "1400,3000", fragment: str = ""
) -> Path:
    """A PNG of a page as Chromium draws it (its plots drawn), ``fragment`` added to
    its address."""
    res = subprocess.run(
        [
            *_chromium_cmd(profile),
            "--hide-scrollbars",
            "--virtual-time-budget=20000",
            f"--screenshot={png}",
            f"--window-size={size}",
            html.resolve().as_uri() + fragment,
        ],
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert res.returncode == 0 and png.is_file(), f"screenshot failed: {res.stderr[-2000:]}"
    return png


# ------------------------------------------------------------------ Table 1


def unmarked(text: str, attrs: Mapping[str, str]) -> str:
    """A Table 1 cell's value without its mark letters (``data-marks``), the
    interval under a simulated value (``data-interval``) and a repeat group's spread
    under it (``data-spread``)."""
    spread = attrs.get("data-spread", "")
    if spread:
        assert text.endswith(spread), (text, attrs)
        text = text[: -len(spread)]
    interval = attrs.get("data-interval", "")
    if interval:
        assert text.endswith(interval), (text, attrs)
        text = text[: -len(interval)]
    for letter in reversed(attrs.get("data-marks", "").split()):
        assert text.endswith(letter), (text, attrs)
        text = text[: -len(letter)]
    return text


def table1_html_rows(html: str) -> list[tuple[str, int, list[tuple[str, dict[str, str]]]]]:
    """``(stem, floor, the ten numeric cells)`` of every data row of Table 1; a cell's
    text is its value without the mark letters (those are in ``data-marks``)."""
    stems_floors = re.findall(r'<tr data-stem="([^"]+)" data-floor="(\d+)">', html)
    rows = []
    for r in parse_tables(html)["table1"]:
        cells = [c for c in r if "num" in c[1].get("class", "")]
        if len(cells) == 11:  # the floor number and ten values
            rows.append([(unmarked(t, a), a) for t, a in cells[1:]])
    assert len(rows) == len(stems_floors), (len(rows), len(stems_floors))
    return [(s, int(f), cells) for (s, f), cells in zip(stems_floors, rows, strict=True)]


TEX_MARK = re.compile(r"\\textsuperscript\{([a-z,]+)\}$")
#: The interval after a simulated value in ``table1.tex`` (``\,$\pm$\,0.010``).
TEX_INTERVAL = re.compile(r"\\,\$\\pm\$\\,[0-9.]+$")
#: A repeat group's spread after a value in ``table1.tex``: ``\,($s$\,0.002)``.
TEX_SPREAD = re.compile(r"\\,\(\$s\$\\,[0-9.]+\)$")


def table1_tex_rows(tex: str, marks: bool = False) -> list[list[str]]:
    """The data rows of ``table1.tex``, split into cells; a cell's interval, a repeat
    group's spread and its mark (``\\textsuperscript{a,b}``) are stripped, or with
    ``marks`` the mark kept as ``(text, "a,b")`` pairs."""
    out: list[list] = []
    for line in tex.splitlines():
        if not line.endswith(r"\\") or "multicolumn" in line or "Simu." in line:
            continue
        cells = []
        for c in re.split(r"(?<!\\)&", line[:-2]):
            c = c.strip()
            m = TEX_MARK.search(c)
            text, letters = (c[: m.start()], m.group(1)) if m else (c, "")
            text = TEX_INTERVAL.sub("", TEX_SPREAD.sub("", text))
            cells.append((text, letters) if marks else text)
        out.append(cells)
    return out
