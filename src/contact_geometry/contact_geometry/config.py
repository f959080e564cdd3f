"""Configuration files: strict YAML and one strict dataclass parser.

- :func:`load_yaml` / :func:`parse_yaml`: YAML read like ``yaml.safe_load``, except that a duplicate mapping key is
  an error (PyYAML's SafeLoader keeps the last of two equal keys, so a typo'd copy of a block in a graph, scene or
  robot file would quietly replace the first);
- :func:`from_dict`: a (frozen) dataclass from a mapping. Every key is checked (an unknown one is refused with a
  "did you mean ..." hint), every value converted by its field's annotation — ``bool``, ``int``, ``float``
  (ints accepted; also a ``"a/b"`` fraction string such as ``1/240``), ``str``, ``pathlib.Path``, ``Literal``,
  ``X | None``, ``tuple[X, ...]``, ``tuple[X, Y]``, ``dict[str, X]``, ``Any`` (taken as it is) and nested
  dataclasses — and a missing field without a default is named.

Every error is a :class:`ConfigError` (a ``ValueError``), or the ``error`` class a caller passes, whose message
starts with ``where`` (the file and the key, e.g. ``scene.yaml: physics.timestep_s: must be a finite number``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

__all__ = ["ConfigError", "StrictLoader", "check_keys", "coerce", "did_you_mean", "from_dict", "load_yaml",
           "parse_yaml"]

T = TypeVar("T")
_FRACTION = re.compile(r"^\s*([0-9.eE+-]+)\s*/\s*([0-9.eE+-]+)\s*$")


class ConfigError(ValueError):
    """An invalid configuration file or entry; the message names the file and the key."""


class StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys (``yaml.constructor.ConstructorError`` naming the key and
    its line)."""

    def construct_mapping(self, node: Any, deep: bool = False) -> dict:
        self.flatten_mapping(node)
        seen = set()
        for key_node, _value_node in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str) -> Any:
    """YAML text parsed like ``yaml.safe_load``, refusing duplicate keys (raises ``yaml.YAMLError``)."""
    return yaml.load(text, Loader=StrictLoader)


def load_yaml(path: str | os.PathLike, what: str = "configuration file", error: type[Exception] = ConfigError,
              missing: type[Exception] | None = None) -> Any:
    """The strict YAML content of the file ``path``. A missing file raises ``missing`` (default ``error``)
    ``"<path>: no such <what>"``; an unreadable one or invalid YAML raises ``error`` naming the path."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise (missing or error)(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror}") from None
    try:
        return parse_yaml(text)
    except yaml.YAMLError as exc:
        raise error(f"{path}: not a valid YAML {what}: {' '.join(str(exc).split())}") from None


def _fail(error: type[Exception], where: str, message: str) -> typing.NoReturn:
    raise error(f"{where}: {message}")


def did_you_mean(word: Any, options: Sequence[str]) -> str:
    """``" (did you mean 'x'?)"`` with the option closest to ``word``, or ``""`` when none is close."""
    hint = difflib.get_close_matches(str(word), list(options), n=1)
    return f" (did you mean {hint[0]!r}?)" if hint else ""


def check_keys(data: Mapping, allowed: Sequence[str], where: str, error: type[Exception] = ConfigError) -> None:
    """Refuse a key of ``data`` that is not in ``allowed``, with the closest allowed one as a hint."""
    allowed = list(allowed)
    for key in data:
        if key not in allowed:
            suggestion = did_you_mean(key, allowed)
            if not isinstance(key, str):  # YAML 1.1 reads on/off/yes/no as booleans
                suggestion = " (a key that is not a string: quote it)"
            _fail(error, where, f"unknown key {key!r}{suggestion}; allowed: {', '.join(allowed)}")


def coerce(value: Any, tp: Any, where: str, error: type[Exception] = ConfigError) -> Any:
    """``value`` checked against, and converted to, the annotation ``tp`` (see the module docstring)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None:
            if type(None) in args:
                return None
            _fail(error, where, "must not be null")
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            return coerce(value, options[0], where, error)
        for option in options:  # a union of several types: the first that takes the value
            try:
                return coerce(value, option, where, error)
            except error:
                continue
        _fail(error, where, f"must be one of {' | '.join(getattr(o, '__name__', str(o)) for o in options)}, "
              f"got {value!r}")
    if origin is Literal:
        if value not in args:
            _fail(error, where, f"must be one of {', '.join(repr(a) for a in args)}, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            _fail(error, where, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(error, where, f"must be an integer, got {value!r}")
        return int(value)
    if tp is float:
        if isinstance(value, str) and (m := _FRACTION.match(value)):
            try:
                value = float(m.group(1)) / float(m.group(2))
            except (ValueError, ZeroDivisionError):
                _fail(error, where, f"must be a number, got {value!r}")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            _fail(error, where, f"must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            _fail(error, where, f"must be a string, got {value!r}")
        return value
    if tp is Path:
        if not isinstance(value, str | os.PathLike):
            _fail(error, where, f"must be a path, got {value!r}")
        return Path(value)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            _fail(error, where, f"must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0], f"{where}[{i}]", error) for i, v in enumerate(value))
        if len(value) != len(args):
            _fail(error, where, f"must be a list of {len(args)} values, got {len(value)}")
        return tuple(coerce(v, a, f"{where}[{i}]", error) for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if origin in (dict, Mapping) or tp is dict:
        if not isinstance(value, Mapping):
            _fail(error, where, f"must be a mapping, got {type(value).__name__}")
        key_tp, value_tp = args or (Any, Any)
        return {coerce(k, key_tp, f"{where} key {k!r}", error): coerce(v, value_tp, f"{where}.{k}", error)
                for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where, error=error)
    raise TypeError(f"{where}: unsupported field type {tp!r}")  # a bug in the dataclass, not in the file


def from_dict(cls: type[T], data: Any, where: str, *, error: type[Exception] = ConfigError,
              given: Mapping[str, Any] | None = None) -> T:
    """An instance of the dataclass ``cls`` from the mapping ``data`` (``None``: empty), every key checked and
    converted; ``given`` fields are set as they are and not read from ``data``. A ``ValueError`` or ``TypeError``
    of the dataclass's own checks (``__post_init__``) is re-raised as ``error`` prefixed with ``where``."""
    given = dict(given or {})
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        _fail(error, where, f"must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.init and f.name not in given]
    check_keys(data, [f.name for f in fields], where, error)
    kwargs = given
    for f in fields:
        if f.name in data:
            kwargs[f.name] = coerce(data[f.name], hints[f.name], f"{where}.{f.name}", error)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            _fail(error, where, f"missing key {f.name!r}")
    try:
        return cls(**kwargs)
    except error:
        raise
    except (TypeError, ValueError) as exc:
        _fail(error, where, str(exc))
