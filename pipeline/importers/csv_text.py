"""CSV/TSV as DAQ software writes it: the ``[csv]`` options of a channel map
(:class:`CsvOptions`) and the text of a file split into its header, units and data
lines (:func:`csv_lines`) so that ``header_row`` counts every line of the file, comments
are only lines that start with the comment character, and column names are read whole
(docs/import.md). The values are parsed by pandas (:func:`pipeline.importers.readers.read_csv`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.config import ConfigError, from_dict
from pipeline.importers.errors import SourceError

__all__ = ["CsvLines", "CsvOptions", "checked_csv_options", "csv_lines", "split_cells"]


@dataclass(frozen=True)
class CsvOptions:
    """``[csv]``: how CSV/TSV files are read.

    ``header_row``: the 0-based line of the column names, every line of the file
    counted (comment lines too); names are read whole and stripped of surrounding
    spaces. ``units_row``: a line of units below it (skipped; ``import --init`` reads
    it). ``skip_rows``: lines to skip after those. ``comment``: lines that *start* with
    it are skipped (elsewhere it is text, ``Load cell #1``). ``decimal``: ``"."`` or
    ``","`` (with ``delimiter = ";"``). ``encoding``: the text's (a byte-order mark is
    dropped). ``files``: options for the files whose name matches a glob
    (``[csv.files."*-controller.csv"]``), over these; the first match applies.
    """

    delimiter: str | None = None
    header_row: int = 0
    units_row: int | None = None
    skip_rows: int = 0
    comment: str | None = None
    decimal: str = "."
    encoding: str = "utf-8"
    files: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        import codecs

        if self.header_row < 0:
            raise ValueError(f"header_row must be >= 0, got {self.header_row}")
        if self.units_row is not None and self.units_row <= self.header_row:
            raise ValueError(
                f"units_row must be below header_row {self.header_row}, got {self.units_row}"
            )
        if self.skip_rows < 0:
            raise ValueError(f"skip_rows must be >= 0, got {self.skip_rows}")
        if self.delimiter is not None and len(self.delimiter) != 1:
            raise ValueError(f"delimiter must be one character, got {self.delimiter!r}")
        if self.comment is not None and len(self.comment) != 1:
            raise ValueError(f"comment must be one character, got {self.comment!r}")
        if self.decimal not in (".", ","):
            raise ValueError(f"decimal must be '.' or ',', got {self.decimal!r}")
        if self.decimal == self.delimiter:
            raise ValueError(f"decimal and delimiter are both {self.decimal!r}")
        try:
            codecs.lookup(self.encoding)
        except LookupError:
            raise ValueError(f"encoding {self.encoding!r} is not a known text encoding") from None

    @property
    def first_data_row(self) -> int:
        """The 0-based line of the first data row (before comment lines are skipped)."""
        return max(self.header_row, self.units_row or 0) + 1 + self.skip_rows

    def for_file(self, name: str) -> CsvOptions:
        """The options of the file ``name``: the first ``files`` glob it matches, over
        these."""
        import fnmatch

        for pattern, table in (self.files or {}).items():
            if fnmatch.fnmatchcase(name, pattern):
                return dataclasses.replace(self, **table, files=None)
        return dataclasses.replace(self, files=None) if self.files else self


def checked_csv_options(csv: CsvOptions) -> CsvOptions:
    """``[csv]`` with every ``[csv.files."<glob>"]`` table checked as options."""
    for pattern, table in (csv.files or {}).items():
        where = f'[csv.files."{pattern}"]'
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: expected a table, got {table!r}")
        if "files" in table:
            raise ConfigError(f"{where}: files: not within [csv.files]")
        base = {k: v for k, v in dataclasses.asdict(csv).items() if v is not None and k != "files"}
        from_dict(CsvOptions, {**base, **table}, where)
    return csv


@dataclass(frozen=True)
class CsvLines:
    """A CSV file's lines as the options read them: ``names`` (stripped), ``units``
    (the units row's cells, or None), ``data`` (the data lines) and ``line_no`` (the
    1-based file line of each data line)."""

    names: tuple[str, ...]
    units: tuple[str, ...] | None
    data: tuple[str, ...]
    line_no: tuple[int, ...]


def split_cells(line: str, sep: str) -> list[str]:
    """The cells of one CSV line (quoted cells as the csv module reads them), stripped."""
    import csv

    return [c.strip() for c in next(csv.reader([line], delimiter=sep), [])]


def csv_lines(path: Path, options: CsvOptions, sep: str) -> CsvLines:
    """The header, units and data lines of a CSV/TSV file (``options`` for this file)."""
    try:
        text = path.read_bytes().decode(options.encoding)
    except UnicodeDecodeError as exc:
        raise SourceError(
            path,
            f"is not {options.encoding} text (byte {exc.start}: {exc.reason}); "
            'give [csv] encoding, e.g. "cp1252" or "latin-1"',
        ) from None
    except OSError as exc:
        raise SourceError(path, f"cannot be read ({exc.strerror or exc})") from None
    lines = text.removeprefix("\ufeff").splitlines()
    if options.header_row >= len(lines):
        raise SourceError(
            path, f"has {len(lines)} lines: no header line {options.header_row} (0-based)"
        )
    names = tuple(split_cells(lines[options.header_row], sep))
    units = None
    if options.units_row is not None:
        if options.units_row >= len(lines):
            raise SourceError(path, f"has {len(lines)} lines: no units line {options.units_row}")
        units = tuple(split_cells(lines[options.units_row], sep))
    data, line_no = [], []
    for i in range(options.first_data_row, len(lines)):
        line = lines[i]
        if not line.strip() or (options.comment and line.startswith(options.comment)):
            continue
        data.append(line)
        line_no.append(i + 1)
    return CsvLines(names, units, tuple(data), tuple(line_no))
