"""The one memo of a pure function's results by the value of its arguments.

:class:`ValueMemo` keys a result by the pickle of the arguments (dataclasses by their
type and compared fields only, :class:`FieldsPickler`), keeps the most recently used
results and drops the least recently used beyond a count and/or a byte bound. It backs
the loop's discrete loops, margins and sweep solutions (:mod:`pipeline.physics.loop`),
a design case's runs by law and a search's points (:mod:`pipeline.physics.design`).
"""

from __future__ import annotations

import dataclasses
import io
import pickle
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

__all__ = ["FieldsPickler", "ValueMemo"]


class FieldsPickler(pickle.Pickler):
    """Pickles a dataclass as its type and its compared fields' values only (not what a
    ``cached_property`` has stored on it since, nor a ``compare=False`` field such as
    a memo of its own)."""

    def reducer_override(self, obj: Any) -> Any:
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            fields = tuple(getattr(obj, f.name) for f in dataclasses.fields(obj) if f.compare)
            return type(obj), fields
        return NotImplemented


class ValueMemo:
    """The latest results of a pure function by the value of its arguments.

    The key is the arguments' pickle (:class:`FieldsPickler`: equal values, equal
    bytes; a value pickled differently only misses; arguments that cannot be pickled
    are computed and not kept), so a hit returns the very result a call would compute,
    bit for bit. Kept, least recently used dropped first: at most ``size`` results
    (None: no count bound) and, with ``max_bytes``, at most that many bytes of results
    as ``nbytes`` counts them, the newest kept whatever its size.
    """

    def __init__(
        self,
        size: int | None = None,
        *,
        max_bytes: int | None = None,
        nbytes: Callable[[Any], int] | None = None,
    ) -> None:
        if size is not None and size < 1:
            raise ValueError(f"a value memo's size must be >= 1 or None, got {size}")
        if (max_bytes is None) != (nbytes is None):
            raise ValueError("a value memo's max_bytes and nbytes go together")
        self.size = size
        self.max_bytes = max_bytes
        self.nbytes = nbytes
        self.results: OrderedDict[bytes, Any] = OrderedDict()
        self._bytes: dict[bytes, int] = {}
        self.kept_bytes = 0

    def get(self, args: tuple[object, ...], compute: Callable[[], Any]) -> Any:
        """The result for ``args``: the kept one, or ``compute()`` kept."""
        buf = io.BytesIO()
        try:
            FieldsPickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(args)
        except (pickle.PicklingError, TypeError, AttributeError):
            return compute()
        key = buf.getvalue()
        if key in self.results:
            self.results.move_to_end(key)
            return self.results[key]
        out = compute()
        self.results[key] = out
        if self.nbytes is not None:
            self._bytes[key] = n = int(self.nbytes(out))
            self.kept_bytes += n
        while len(self.results) > 1 and (
            (self.size is not None and len(self.results) > self.size)
            or (self.max_bytes is not None and self.kept_bytes > self.max_bytes)
        ):
            self._drop_oldest()
        return out

    def _drop_oldest(self) -> None:
        key, _ = self.results.popitem(last=False)
        self.kept_bytes -= self._bytes.pop(key, 0)

    def clear(self) -> None:
        """Forget every kept result."""
        self.results.clear()
        self._bytes.clear()
        self.kept_bytes = 0
