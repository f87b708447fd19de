"""scipy imported without its array-API docstring notes (issue 24: start-up).

scipy 1.15+ decorates some 650 of its public functions at import time
(``scipy._lib._array_api.xp_capabilities``): the decorator parses each function's
docstring with numpydoc (``FunctionDoc``) and writes it back with a table of the array
libraries the function supports. Importing ``scipy.signal`` spends a third of its time
there (0.4-0.5 s of CPU of 1.4 s measured here, in every process that imports it: a
cold day's main process imports it before it forks its first workers, on one core).

:func:`install` makes that decorator leave each docstring as it is (its leading blank
lines aside): the capabilities are still registered (scipy's table, read by its own
tests only), no function, signature or number changes, and ``help()`` of a scipy
function in a process of the command shows its docstring without the
table. The ``shaketable`` command installs it (:func:`pipeline.cli.main`, before any
stage imports scipy); ``import pipeline`` in a user's own process does not, so there
scipy's docstrings stay whole. It costs nothing until scipy is imported. A scipy
without that module or name is left alone.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Callable, Sequence
    from importlib.abc import Loader
    from importlib.machinery import ModuleSpec
    from types import ModuleType

__all__ = ["PlainDoc", "install"]

#: The scipy module whose ``FunctionDoc`` the decorator calls.
ARRAY_API_MODULE = "scipy._lib._array_api"


class PlainDoc:
    """What ``xp_capabilities`` asks of numpydoc's ``FunctionDoc(f)``, without parsing:
    any section (an empty list it appends the note to, dropped) and ``str()``, a
    signature line then ``f``'s docstring as it was."""

    def __init__(self, f: Callable[..., Any]) -> None:
        self._text = getattr(f, "__doc__", None) or ""
        self._sections: dict[str, list[str]] = {}

    def __getitem__(self, section: str) -> list[str]:
        return self._sections.setdefault(section, [])

    def __str__(self) -> str:
        return "\n" + self._text


def _patch(module: ModuleType) -> None:
    if hasattr(module, "FunctionDoc"):
        module.FunctionDoc = PlainDoc  # type: ignore[attr-defined]


class _PatchingLoader:
    """The module's own loader, then :func:`_patch` of the module it made (the loader
    and finder protocols by their methods: ``importlib.abc`` would cost ``import
    pipeline`` 25 ms, a tenth of a warm run)."""

    def __init__(self, loader: Loader) -> None:
        self._loader = loader

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        _patch(module)

    def __getattr__(self, name: str) -> Any:  # get_source, get_code, ...: the loader's own
        return getattr(self._loader, name)


class _Finder:
    """Finds :data:`ARRAY_API_MODULE` with the other finders, its loader wrapped in
    :class:`_PatchingLoader`; once (it leaves ``sys.meta_path`` when it has found it)."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        if fullname != ARRAY_API_MODULE:
            return None
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None)
            if finder is self or find is None:
                continue
            spec = find(fullname, path, target)
            if spec is not None:
                break
        else:
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        if spec.loader is not None:
            spec.loader = _PatchingLoader(spec.loader)
        return spec


def install() -> None:
    """Make scipy's array-API decorator keep docstrings as they are (:class:`PlainDoc`):
    at once if scipy's module is loaded already (the functions decorated so far keep
    their notes), else when it is first imported. Calling it again does nothing more."""
    module = sys.modules.get(ARRAY_API_MODULE)
    if module is not None:
        _patch(module)
    elif not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
