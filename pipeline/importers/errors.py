"""The importer's errors: a bad channel map is a :class:`pipeline.config.ConfigError`
(the map file, the table and the key); a source file that does not fit its map is a
:class:`SourceError` (the source file, the channel and the map key)."""

from __future__ import annotations

from pathlib import Path


class SourceError(ValueError):
    """A DAQ file that cannot be imported with its channel map.

    ``str()`` names the source file, then (when the problem belongs to one) the channel
    and the map key that led to it, then the problem::

        daq/03.csv: channel floor2_acc ([channels.floor2_acc] source): no column
        'Floor 2 acc' (columns: ...)
    """

    def __init__(
        self,
        path: Path | str,
        problem: str,
        *,
        channel: str | None = None,
        key: str | None = None,
        array: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.array = array  # the array of the file at fault (a reader's error)
        self.channel = channel
        self.key = key
        self.problem = problem
        where = ""
        if channel is not None:
            where = f"channel {channel}"
            if key is not None:
                where += f" ({key})"
            where += ": "
        super().__init__(f"{self.path}: {where}{problem}")

    def for_channel(self, channel: str, key: str) -> SourceError:
        """This error, attributed to ``channel`` and its map ``key`` (if not already)."""
        if self.channel is not None:
            return self
        return SourceError(self.path, self.problem, channel=channel, key=key, array=self.array)


__all__ = ["SourceError"]
