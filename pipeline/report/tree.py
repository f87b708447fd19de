"""JSON-like objects (validation, provenance, settings) as trees of renderable nodes for
the pages' generic ``tree`` macro (:func:`tree`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["tree"]


def _scalar_text(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        f = float(v)
        return "–" if not math.isfinite(f) else f"{f:.6g}"
    return str(v)


def _is_scalar(v: Any) -> bool:
    return not isinstance(v, Mapping | list | tuple | np.ndarray)


def _is_flat(v: Any) -> bool:
    """A scalar or a list of scalars."""
    if isinstance(v, np.ndarray):
        return v.ndim <= 1
    if isinstance(v, list | tuple):
        return all(_is_scalar(x) for x in v)
    return _is_scalar(v)


def _flat_text(v: Any) -> str:
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, list | tuple):
        return ", ".join(_scalar_text(x) for x in v)
    return _scalar_text(v)


def tree(obj: Any) -> dict[str, Any]:
    """A JSON-like object as a tree of renderable nodes (for the ``tree`` macro).

    * a scalar or a list of scalars: ``{"type": "text", "text": ...}``;
    * a mapping whose values are all mappings of flat values, or a list of such
      mappings: ``{"type": "matrix", "columns": [...], "rows": [(key, [texts])]}``;
    * any other mapping: ``{"type": "kv", "items": [(key, node)]}``;
    * any other list: a ``kv`` node keyed by index.
    """
    if _is_flat(obj):
        return {"type": "text", "text": _flat_text(obj)}
    items: list[tuple[str, Any]]
    if isinstance(obj, Mapping):
        items = [(str(k), v) for k, v in obj.items()]
    else:
        items = [(str(i), v) for i, v in enumerate(obj)]
    if items and all(
        isinstance(v, Mapping) and all(_is_flat(x) for x in v.values()) for _, v in items
    ):
        columns = list(dict.fromkeys(str(c) for _, v in items for c in v))
        rows = [
            (k, [_flat_text(v.get(c, "")) if c in v else "" for c in columns]) for k, v in items
        ]
        return {"type": "matrix", "columns": columns, "rows": rows}
    return {"type": "kv", "items": [(k, tree(v)) for k, v in items]}
