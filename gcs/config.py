"""Strict YAML → frozen dataclass parsing: unknown keys, wrong types and bad values name their key path."""
import dataclasses
import math
import types
import typing
from typing import Any

import yaml


class ConfigError(ValueError):
    """A bad configuration value; ``str()`` is ``"path: message"``."""

    def __init__(self, path: str, message: str):
        super().__init__(f"{path}: {message}" if path else message)
        self.path = path


def check(condition: bool, path: str, message: str) -> None:
    if not condition:
        raise ConfigError(path, message)


def field(default=dataclasses.MISSING, *, minimum=None, exclusive: bool = True, maximum=None):
    """A dataclass field with a numeric range: ``minimum`` (exclusive unless told) and ``maximum``."""
    meta = {"minimum": minimum, "exclusive": exclusive, "maximum": maximum}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: default, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _join(path: str, key) -> str:
    return f"{path}[{key}]" if isinstance(key, int) else (f"{path}.{key}" if path else str(key))


def _number(value, path: str, kind: type):
    check(isinstance(value, (int, float)) and not isinstance(value, bool), path,
          f"must be a number, got {value!r}" if kind is float else f"must be an integer, got {value!r}")
    check(kind is float or isinstance(value, int) or float(value).is_integer(), path,
          f"must be an integer, got {value!r}")
    check(math.isfinite(value), path, f"must be finite, got {value!r}")
    return kind(value)


def _value(hint, value, path: str):
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        return _value(next(a for a in args if a is not type(None)), value, path)
    if dataclasses.is_dataclass(hint):
        return parse(hint, value, path)
    if hint in (float, int):
        return _number(value, path, hint)
    if hint is str:
        check(isinstance(value, str), path, f"must be a string, got {value!r}")
        return value
    if hint is bool:
        check(isinstance(value, bool), path, f"must be true or false, got {value!r}")
        return value
    if origin is tuple:
        check(isinstance(value, (list, tuple)), path, f"must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_value(args[0], v, _join(path, i)) for i, v in enumerate(value))
        check(len(value) == len(args), path, f"must have {len(args)} items, got {len(value)}")
        return tuple(_value(a, v, _join(path, i)) for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        check(isinstance(value, dict), path, f"must be a mapping, got {value!r}")
        return {_value(args[0], k, _join(path, k)): _value(args[1], v, _join(path, k)) for k, v in value.items()}
    raise TypeError(f"unsupported type {hint!r} at {path}")


def _in_range(value, meta, path: str) -> None:
    low, high = meta.get("minimum"), meta.get("maximum")
    if low is not None:
        ok = value > low if meta.get("exclusive", True) else value >= low
        check(ok, path, f"must be {'>' if meta.get('exclusive', True) else '>='} {low}, got {value!r}")
    if high is not None:
        check(value <= high, path, f"must be <= {high}, got {value!r}")


def parse(cls, data: Any, path: str = ""):
    """Build dataclass ``cls`` from a mapping, strictly: every key known, every value typed and in range."""
    check(isinstance(data, dict), path, f"must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        check(key in names, _join(path, key), f"unknown key (expected one of: {', '.join(names)})")
    values = {}
    for name, f in names.items():
        key_path = _join(path, name)
        if name not in data:
            check(f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING,
                  key_path, "missing")
            continue
        values[name] = _value(hints[name], data[name], key_path)
        if isinstance(values[name], (int, float)) and not isinstance(values[name], bool):
            _in_range(values[name], f.metadata, key_path)
    return cls(**values)


def to_plain(obj):
    """Dataclasses and tuples as plain dicts and lists, for writing YAML back."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    return obj


def read_yaml(path) -> Any:
    """YAML from a file; an unreadable or malformed file is a ConfigError naming the place."""
    try:
        with open(path, encoding="utf-8") as f:
            return yaml.safe_load(f)
    except OSError as exc:
        raise ConfigError("", f"{path}: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ConfigError("", f"{path}: not valid YAML{where}: {getattr(exc, 'problem', exc)}") from exc
