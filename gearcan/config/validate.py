"""Key-path validation of YAML mappings: read typed values, reject unknown keys, name the path in every error."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from gearcan.errors import ConfigError

T = TypeVar("T")
_MISSING: Any = object()


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file; errors name the file (and line, when yaml gives one)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError("", f"cannot read: {exc.strerror or exc}", source=str(p)) from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise ConfigError("", f"{where}invalid YAML ({getattr(exc, 'problem', exc)})", source=str(p)) from exc


def _type_name(t: Any) -> str:
    names = {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a mapping",
    }
    return names.get(t, getattr(t, "__name__", str(t)))


class Node:
    """A mapping being validated at ``path`` (e.g. ``"estimator.tuning"``) of file ``source``."""

    def __init__(self, data: Any, path: str = "", source: str | None = None) -> None:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ConfigError(path or "(top level)", f"{data!r} is not a mapping", source)
        self.data: Mapping[str, Any] = data
        self.path = path
        self.source = source
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, message: str) -> ConfigError:
        return ConfigError(self.key(name), message, self.source)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self._used.add(name)
        if name not in self.data:
            if default is _MISSING:
                raise self.error(name, "is required")
            return default
        return self.data[name]

    def get(
        self, name: str, typ: type[T], default: Any = _MISSING, check: Callable[[T], str | None] | None = None
    ) -> T:
        """A scalar of type ``typ`` (int accepted for float); ``check`` returns an error text or None."""
        value = self.raw(name, default)
        if value is default and default is not _MISSING:
            return value  # type: ignore[no-any-return]
        ok = isinstance(value, typ) and not (typ is int and isinstance(value, bool))
        if typ is float and isinstance(value, int) and not isinstance(value, bool):
            value, ok = float(value), True
        if typ is float and ok and not math.isfinite(value):
            ok = False
        if not ok:
            raise self.error(name, f"{value!r} is not {_type_name(typ)}")
        if check is not None:
            problem = check(value)
            if problem:
                raise self.error(name, f"{value!r} {problem}")
        return value  # type: ignore[no-any-return]

    def floats(self, name: str, default: Any = _MISSING, length: int | None = None) -> tuple[float, ...]:
        value = self.raw(name, default)
        if value is default and default is not _MISSING:
            return tuple(value) if value is not None else value  # type: ignore[no-any-return]
        if not isinstance(value, list) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value
        ):
            raise self.error(name, f"{value!r} is not a list of numbers")
        if length is not None and len(value) != length:
            raise self.error(name, f"{value!r} must have {length} values")
        return tuple(float(v) for v in value)

    def child(self, name: str, default: Any = _MISSING) -> Node:
        value = self.raw(name, {} if default is _MISSING else default)
        if value is None and default is not _MISSING:
            value = {}
        return Node(value, self.key(name), self.source)

    def finish(self) -> None:
        """Reject keys that were never read."""
        unknown = [k for k in self.data if k not in self._used]
        if unknown:
            raise self.error(str(unknown[0]), f"unknown key (known here: {', '.join(sorted(self._used)) or 'none'})")


def positive(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def non_negative(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


def one_of(*choices: str) -> Callable[[str], str | None]:
    def check(v: str) -> str | None:
        return None if v in choices else f"is not one of {', '.join(choices)}"

    return check
