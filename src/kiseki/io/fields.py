"""Typed, located access to fields of a parsed TOML document.

Every failure raises :class:`kiseki.errors.InputError` naming the file and the dotted field.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

from kiseki.errors import InputError
from kiseki.io.guard import check_input_file

_MISSING = object()


def load_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; syntax errors name the file and line."""
    p = check_input_file(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise InputError("file not found", source=p) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file ({exc})", source=p) from exc
    return loads_toml(text, source=str(p))


def loads_toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise InputError("malformed TOML: arrays or tables nested too deep to read (thousands "
                         "of levels)", source=source) from None
    except tomllib.TOMLDecodeError as exc:
        text = str(exc)
        found = re.search(r"\(at line (\d+), column (\d+)\)", text)
        line = getattr(exc, "lineno", None) or (int(found.group(1)) if found else None)
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", text)
        if found:
            msg += f" (column {found.group(2)})"
        raise InputError(f"malformed TOML: {msg}", source=source, line=line) from exc


def _as_float(value) -> float | None:
    """``value`` as a float, or None for an integer too large for a double."""
    try:
        return float(value)
    except OverflowError:
        return None


def _shown(value, limit: int = 60) -> str:
    """A value as an error shows it: its repr, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


class Fields:
    """A TOML table with its file name and dotted path, for located errors."""

    def __init__(self, table: dict[str, Any], source: str, path: str = "") -> None:
        if not isinstance(table, dict):
            raise InputError("expected a table", source=source, field=path or None)
        self.table = table
        self.source = source
        self.path = path

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def check_keys(self, allowed) -> None:
        """Refuse keys outside ``allowed`` (a typo must not pass as a default)."""
        import difflib

        for key in self.table:
            if key not in allowed:
                near = difflib.get_close_matches(key, list(allowed), n=1)
                hint = f"; did you mean '{near[0]}'?" if near else \
                    f" (expected: {', '.join(sorted(allowed))})"
                raise self.error(key, f"unknown key{hint}")

    def error(self, key: str, message: str) -> InputError:
        return InputError(message, source=self.source, field=self._name(key))

    def has(self, key: str) -> bool:
        return key in self.table

    def sub(self, key: str, required: bool = True) -> Fields:
        if key not in self.table:
            if required:
                raise self.error(key, "missing table")
            return Fields({}, self.source, self._name(key))
        return Fields(self.table[key], self.source, self._name(key))

    def tables(self, key: str) -> list[Fields]:
        value = self.table.get(key)
        if not isinstance(value, list) or not value:
            raise self.error(key, f"expected one or more [[{key}]] tables")
        return [Fields(v, self.source, f"{self._name(key)}[{i}]") for i, v in enumerate(value)]

    def number(self, key: str, default: Any = _MISSING, *, minimum: float | None = None,
               maximum: float | None = None, positive: bool = False) -> float:
        value = self.table.get(key, default)
        if value is _MISSING:
            raise self.error(key, "missing (expected a number)")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"expected a number, got {_shown(value)}")
        value = _as_float(value)
        if value is None:
            raise self.error(key, "expected a number, got an integer beyond the range of a "
                                  "double (more than 308 digits)")
        if not math.isfinite(value):
            raise self.error(key, f"expected a finite number, got {value}")
        if positive and value <= 0:
            raise self.error(key, f"must be > 0, got {value}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be <= {maximum}, got {value}")
        return value

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        value = self.table.get(key, default)
        if value is _MISSING:
            raise self.error(key, "missing (expected an integer)")
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {_shown(value)}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}, got {value}")
        return int(value)

    def string(self, key: str, default: Any = _MISSING) -> str:
        value = self.table.get(key, default)
        if value is _MISSING:
            raise self.error(key, "missing (expected a string)")
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, f"expected a non-empty string, got {_shown(value)}")
        return value.strip()

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        value = self.table.get(key, default)
        if value is _MISSING or not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {_shown(value)}")
        return value

    def numbers(self, key: str, length: int | None = None, default: Any = _MISSING
                ) -> list[float]:
        value = self.table.get(key, default)
        if value is _MISSING:
            raise self.error(key, "missing (expected a list of numbers)")
        if not isinstance(value, list) or any(
            isinstance(v, bool) or not isinstance(v, int | float) or _as_float(v) is None
            or not math.isfinite(_as_float(v)) for v in value
        ):
            raise self.error(key, f"expected a list of finite numbers, got {_shown(value)}")
        if length is not None and len(value) != length:
            raise self.error(key, f"expected {length} numbers, got {len(value)}")
        return [float(v) for v in value]

    def integers(self, key: str, default: Any = _MISSING) -> list[int]:
        """A list of integers (``1.7`` or ``2.0`` refused: a count is written as one)."""
        value = self.table.get(key, default)
        if value is _MISSING:
            raise self.error(key, "missing (expected a list of integers)")
        if not isinstance(value, list) or any(
                isinstance(v, bool) or not isinstance(v, int) for v in value):
            raise self.error(key, f"expected a list of integers, got {value!r}")
        return [int(v) for v in value]

    def check_tree(self, schema: dict) -> None:
        """Refuse unknown keys here and in the sub-tables ``schema`` describes: a mapping of
        allowed key -> ``None`` (a value), a dict (a table), or a one-element list of dict
        (an array of tables)."""
        self.check_keys(schema)
        for key, sub in schema.items():
            if sub is None or key not in self.table:
                continue
            if isinstance(sub, list):
                value = self.table[key]
                if isinstance(value, list):
                    for i, v in enumerate(value):
                        Fields(v, self.source, f"{self._name(key)}[{i}]").check_tree(sub[0])
            elif isinstance(self.table[key], dict):
                self.sub(key).check_tree(sub)

    def strings(self, key: str, default: Any = _MISSING) -> list[str]:
        value = self.table.get(key, default)
        if value is _MISSING:
            raise self.error(key, "missing (expected a list of strings)")
        if not isinstance(value, list) or any(not isinstance(v, str) for v in value):
            raise self.error(key, f"expected a list of strings, got {value!r}")
        return list(value)
