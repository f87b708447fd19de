"""Typed configuration, loaded from TOML and validated.

Each stage owns a frozen config dataclass with documented defaults
(:class:`pipeline.reconstruct.ReconstructConfig`, ...). :class:`PipelineConfig` groups
them, one TOML table per stage::

    [reconstruct]
    chain_lowpass_hz = 20.0

Unknown keys and values of the wrong type are errors that name the key
(``ConfigError: configs/x.toml: [reconstruct] chain_lowpass_hz: expected a number,
got 'abc'``; ``... [reconstruct]: unknown key 'chain_lowpas_hz' (did you mean
'chain_lowpass_hz'?)``). Missing keys take the defaults. A value a stage config
rejects in its own checks (``__post_init__``) is an error naming the table.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin

__all__ = ["ConfigError", "PipelineConfig", "config_hash", "from_dict", "load_config", "to_dict"]

T = TypeVar("T")


class ConfigError(ValueError):
    """An invalid configuration: the message names the file, table and key."""


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (tuple, list):
        return "a list"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


def _convert(value: Any, tp: Any, where: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(
            f"{where}: expected {' or '.join(_type_name(a) for a in args if a is not type(None))}"
            f", got {value!r}"
        )
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = get_args(tp)
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            items = [_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value)]
        elif origin is tuple and args:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            items = [
                _convert(v, a, f"{where}[{i}]")
                for i, (v, a) in enumerate(zip(value, args, strict=True))
            ]
        else:
            inner = args[0] if args else Any
            items = [_convert(v, inner, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return dict(value)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return from_dict(tp, value, where)
    raise ConfigError(f"{where}: unsupported config type {tp!r}")


def _did_you_mean(name: str, valid: typing.Iterable[str]) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(valid), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def from_dict(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """Build dataclass ``cls`` from a TOML table, validating keys and types."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        valid = ", ".join(sorted(fields)) or "(none)"
        raise ConfigError(
            f"{where or 'config'}: unknown key {unknown[0]!r}{_did_you_mean(unknown[0], fields)}"
            f" (valid keys: {valid})"
        )
    kwargs = {}
    for name, value in data.items():
        key = f"{where} {name}" if where.endswith("]") else f"{where}.{name}" if where else name
        kwargs[name] = _convert(value, hints[name], key)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where or 'config'}: {exc}") from exc


def to_dict(obj: Any) -> Any:
    """A JSON/TOML-ready dict of a config dataclass (None values dropped)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_dict(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if getattr(obj, f.name) is not None
        }
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def config_hash(obj: Any) -> str:
    """Stable hash of a config dataclass (or any JSON-ready value)."""
    blob = json.dumps(to_dict(obj), sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class IngestConfig:
    """Ingest options.

    ``pre_start_required_s``: quiet data wanted before the start event (less is
    flagged ``short_pre_start``: offsets and noise levels then rest on less data).
    """

    pre_start_required_s: float = 0.5


def _stage_configs() -> dict[str, type]:
    from pipeline.identify import IdentifyConfig
    from pipeline.reconstruct import ReconstructConfig
    from pipeline.report.settings import ReportConfig
    from pipeline.resimulate import ResimulateConfig
    from pipeline.sweep import SweepConfig

    return {
        "ingest": IngestConfig,
        "reconstruct": ReconstructConfig,
        "identify": IdentifyConfig,
        "resimulate": ResimulateConfig,
        "report": ReportConfig,
        "sweep": SweepConfig,
    }


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """All stage configs. Build with :func:`load_config` or ``PipelineConfig.default()``."""

    stages: dict[str, Any]

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["stages"][name]
        except KeyError:
            raise AttributeError(name) from None

    @classmethod
    def default(cls) -> PipelineConfig:
        return cls({name: c() for name, c in _stage_configs().items()})

    def as_dict(self) -> dict[str, Any]:
        return {name: to_dict(c) for name, c in self.stages.items()}

    def hash(self, *sections: str) -> str:
        names = sections or tuple(sorted(self.stages))
        return config_hash({n: to_dict(self.stages[n]) for n in names})


def load_config(path: str | Path | None) -> PipelineConfig:
    """Load and validate a pipeline TOML config; ``None`` gives the defaults."""
    if path is None:
        return PipelineConfig.default()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {p} cannot be read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    classes = _stage_configs()
    unknown = sorted(set(data) - set(classes))
    if unknown:
        raise ConfigError(
            f"{p}: unknown table [{unknown[0]}]{_did_you_mean(unknown[0], classes)}"
            f" (valid tables: {', '.join(sorted(classes))})"
        )
    stages: dict[str, Any] = {}
    for name, cls in classes.items():
        table = data.get(name, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{p}: [{name}] must be a table")
        try:
            stages[name] = from_dict(cls, table, f"[{name}]")
        except ConfigError as exc:
            raise ConfigError(f"{p}: {exc}") from None
    return PipelineConfig(stages)
