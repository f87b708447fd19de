"""The ingest's one error: a raw file that cannot be used."""

from __future__ import annotations

from pathlib import Path


class IngestError(ValueError):
    """A raw file that cannot be ingested. ``str()`` names the file and the problem."""

    def __init__(self, path: Path | str, problem: str, topic: str | None = None) -> None:
        self.path = Path(path)
        self.topic = topic
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
