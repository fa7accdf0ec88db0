"""Typed, validated loading of YAML configuration into frozen dataclasses.

:func:`build` turns a parsed mapping into a dataclass instance, checking every
key against the dataclass's fields and every value against its type hint.
A mistake raises :class:`~study.errors.ProtocolError` naming the file, the key
path (``questionnaire.items[3].text``) and what was expected. Supported hints:
``bool``, ``int``, ``float``, ``str``, ``Literal[...]``, ``X | None``,
``tuple[X, ...]`` and nested dataclasses.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from study.errors import ProtocolError

T = TypeVar("T")


def read_yaml_mapping(path: Path) -> dict[str, Any]:
    """Read a YAML file whose top level must be a mapping."""
    if not path.is_file():
        raise ProtocolError(str(path), "<file>", "file not found; pass the path of a YAML file")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ProtocolError(str(path), "<file>", f"not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ProtocolError(str(path), "<root>", "expected a mapping of keys at the top level")
    return data


def content_hash(data: Any) -> str:
    """SHA-256 of the canonical JSON form of ``data`` (independent of YAML layout and comments)."""
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return "sha256:" + hashlib.sha256(canonical.encode("utf-8")).hexdigest()


def build(cls: type[T], data: Any, *, file: str, path: str = "") -> T:
    """Build dataclass ``cls`` from ``data``, validating keys and types."""
    if not isinstance(data, dict):
        raise ProtocolError(file, path or "<root>", f"expected a mapping for {cls.__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ProtocolError(
            file, _join(path, unknown[0]), f"unknown key; expected one of {sorted(fields)}"
        )
    values: dict[str, Any] = {}
    for name, field in fields.items():
        key_path = _join(path, name)
        if name not in data:
            has_default = (
                field.default is not dataclasses.MISSING
                or field.default_factory is not dataclasses.MISSING
            )
            if has_default:
                continue
            raise ProtocolError(file, key_path, "missing; this key is required")
        values[name] = _convert(hints[name], data[name], file=file, path=key_path)
    return cls(**values)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _convert(hint: Any, value: Any, *, file: str, path: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(inner, value, file=file, path=path)
    if origin is typing.Literal:
        if value not in args:
            raise ProtocolError(file, path, f"expected one of {list(args)}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            raise ProtocolError(file, path, f"expected a list, got {type(value).__name__}")
        return tuple(
            _convert(args[0], item, file=file, path=f"{path}[{i}]") for i, item in enumerate(value)
        )
    if dataclasses.is_dataclass(hint):
        return build(hint, value, file=file, path=path)  # type: ignore[arg-type]
    if hint is bool:
        if not isinstance(value, bool):
            raise ProtocolError(file, path, f"expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProtocolError(file, path, f"expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ProtocolError(file, path, f"expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str) or not value.strip():
            raise ProtocolError(file, path, f"expected a non-empty text, got {value!r}")
        return value
    raise TypeError(f"unsupported type hint {hint!r} at {path}")  # programming error
