"""Reading stage parameters: a params file's sections into each stage's settings dataclass.

The dataclasses (``pipeline.settings`` and the sim/ stage modules) declare the knobs, their
defaults and their constraints; ``params.yaml`` at the
repository root holds the same values for DVC to track (a test keeps the two
equal).  A user's params file may set any subset; unknown keys and wrong types
are refused with the file and key named.
"""
from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, Mapping

import yaml

from .errors import Defect, InputError


def _check(value: Any, annotation: Any) -> Any:
    """Coerce ``value`` to ``annotation`` or raise TypeError."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        for option in typing.get_args(annotation):
            try:
                return _check(value, option)
            except TypeError:
                continue
        raise TypeError
    if annotation is type(None):
        if value is None:
            return None
        raise TypeError
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise TypeError
        args = typing.get_args(annotation)
        item = args[0] if args else Any
        return tuple(_check(v, item) for v in value)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise TypeError
        return dict(value)
    if annotation is Any:
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise TypeError
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise TypeError
        return value
    if typing.get_origin(annotation) is typing.Literal:
        if value not in typing.get_args(annotation):
            raise TypeError
        return value
    raise TypeError


def from_mapping(cls, mapping: Mapping | None, source: str = "params", section: str = ""):
    """Build the dataclass ``cls`` from a mapping, naming the file and key on error."""
    mapping = dict(mapping or {})
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}
    defects = []
    where = f"{section}." if section else ""
    for key in sorted(set(mapping) - fields):
        defects.append(Defect(source, f"{where}{key}", f"unknown parameter (known: {', '.join(sorted(fields))})"))
    values = {}
    for key in sorted(set(mapping) & fields):
        try:
            values[key] = _check(mapping[key], hints[key])
        except TypeError:
            defects.append(Defect(source, f"{where}{key}", f"{mapping[key]!r} is not {_describe(hints[key])}"))
    if defects:
        raise InputError(defects)
    try:
        return cls(**values)
    except ValueError as exc:
        raise InputError(Defect(source, section, str(exc))) from None


def _describe(annotation) -> str:
    if typing.get_origin(annotation) is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(annotation))
    return f"of type {getattr(annotation, '__name__', str(annotation))}"


def to_mapping(params) -> dict:
    out = {}
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def read_params_file(path: str | Path | None) -> dict:
    """The raw sections of a params file ({} when no file is given)."""
    if path is None:
        return {}
    path = Path(path)
    try:
        loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(Defect(str(path), "", "params file not found")) from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputError(Defect(str(path), "", f"not valid YAML ({str(exc).splitlines()[0]})")) from None
    if loaded is None:
        return {}
    if not isinstance(loaded, dict) or not all(isinstance(v, (dict, type(None))) for v in loaded.values()):
        raise InputError(Defect(str(path), "", "expected a mapping of stage name to a mapping of parameters"))
    return {k: (v or {}) for k, v in loaded.items()}
