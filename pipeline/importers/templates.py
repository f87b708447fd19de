"""The channel map's shorthands: ``source``/``sources`` templates at the top level,
filled in per trial (:func:`fill_templates`: ``{trial}``, ``{sequence}``, ``{name}``),
and the ``TODO`` markers a drafted map holds until the engineer fills them in
(:func:`todo_keys`, ``shaketable import --check``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from pipeline.config import ConfigError

__all__ = ["PLACEHOLDERS", "fill_templates", "todo_keys"]


#: The placeholders of the map's ``source``/``sources`` templates.
PLACEHOLDERS = ("trial", "sequence", "name")


def fill_templates(
    source_pattern: str | None,
    sources_patterns: Mapping[str, str] | None,
    t: Any,
    trial_md: Mapping[str, str],
    twhere: str,
) -> tuple[Any, frozenset[str], str | None]:
    """The trial with the map's ``source``/``sources`` templates filled in where it has
    none of its own: ``{sequence}`` (two digits), ``{name}``, ``{trial}`` (both,
    ``05-el-centro-mbb3``). Also the aliases filled in and, if the trial's source was,
    its ``{trial}``."""
    seq = f"{int(trial_md['sequence']):02d}"
    fields = {"sequence": seq, "name": trial_md.get("name", ""), "trial": ""}
    fields["trial"] = f"{seq}-{fields['name']}" if fields["name"] else seq

    def fill(pattern: str, key: str) -> str:
        try:
            return pattern.format(**fields)
        except (KeyError, IndexError, ValueError) as exc:
            raise ConfigError(
                f"[top level] {key}: {pattern!r}: bad placeholder {exc} (placeholders: "
                f"{', '.join('{' + p + '}' for p in PLACEHOLDERS)}) ({twhere})"
            ) from None

    source, main = t.source, None
    if source is None and source_pattern is not None:
        source, main = fill(source_pattern, "source"), fields["trial"]
    sources = dict(t.sources or {})
    filled = set()
    for alias, pattern in (sources_patterns or {}).items():
        if alias not in sources:
            sources[alias] = fill(str(pattern), f"sources.{alias}")
            filled.add(alias)
    t = dataclasses.replace(t, source=source, sources=sources or None)
    return t, frozenset(filled), main


def todo_keys(data: Any, where: str = "") -> list[str]:
    """Where a map still holds a ``TODO`` (a string starting with it, as ``import
    --init`` drafts what the files cannot know), each as ``key path: the text``
    (``rig.floor_masses_kg: TODO ...``, ``trials 3.start_s: TODO ...``)."""
    if isinstance(data, str):
        return [f"{where}: {data}"] if data.lstrip().upper().startswith("TODO") else []
    found: list[str] = []
    if isinstance(data, dict):
        for key, value in data.items():
            found += todo_keys(value, f"{where}.{key}" if where else str(key))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            found += todo_keys(value, f"{where} {i + 1}")
    return found
