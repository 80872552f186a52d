"""Small TOML helpers: checked reading of tables and a writer that round-trips exactly.

Reading uses the standard library's ``tomllib``. Every error names the file, the key
and what is wrong, e.g. ``paper.toml: [[mode]] 2 .piezo_den: expected 3 numbers
[1, 2 z w, w^2], got 2``.

Writing needs no dependency: the files are flat tables of numbers, strings and lists.
Floats are written with ``repr``, the shortest text that reads back to the same
double, so a written file loads bit-exactly.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

TomlValue = bool | int | float | str | Sequence[Any] | Mapping[str, Any]


class TableReader:
    """Typed access to one TOML table; errors read ``FILE: WHERE .KEY: problem``."""

    def __init__(self, file_label: str, where: str, table: Mapping[str, Any], path: str = "") -> None:
        self.file_label = file_label
        self.where = where
        self.path = path
        if not isinstance(table, Mapping):
            raise self.error("", f"expected a table, got {_kind(table)}")
        self.table = table

    def error(self, key: str, problem: str) -> ValueError:
        if not self.where:
            return ValueError(f"{self.file_label}: {key or 'file'}: {problem}")
        key_part = f" .{key}" if key else ""
        return ValueError(f"{self.file_label}: {self.where}{key_part}: {problem}")

    def check_keys(self, allowed: Sequence[str]) -> None:
        """Refuse unknown keys (typos would otherwise be ignored silently)."""
        for key in self.table:
            if key not in allowed:
                raise self.error(key, f"unknown key; expected one of {', '.join(allowed)}")

    def has(self, key: str) -> bool:
        return key in self.table

    def _get(self, key: str, required: bool) -> Any:
        if key not in self.table:
            if required:
                raise self.error(key, "missing")
            return None
        return self.table[key]

    def number(self, key: str, required: bool = True, default: float | None = None) -> float | None:
        value = self._get(key, required)
        if value is None:
            return default
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"expected a number, got {_kind(value)} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"expected a finite number, got {value!r}")
        return value

    def positive(self, key: str, required: bool = True, default: float | None = None) -> float | None:
        value = self.number(key, required, default)
        if value is not None and value <= 0:
            raise self.error(key, f"expected a positive number, got {value!r}")
        return value

    def integer(self, key: str, required: bool = True, default: int | None = None) -> int | None:
        value = self._get(key, required)
        if value is None:
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {_kind(value)} {value!r}")
        return int(value)

    def string(self, key: str, required: bool = True, default: str | None = None) -> str | None:
        value = self._get(key, required)
        if value is None:
            return default
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {_kind(value)} {value!r}")
        return value

    def numbers(self, key: str, length: int | None = None, what: str = "", required: bool = True) -> list[float] | None:
        """A list of finite numbers, of ``length`` entries if given (``what`` describes them)."""
        value = self._get(key, required)
        if value is None:
            return None
        shape = f"{length} numbers" if length is not None else "a list of numbers"
        shape += f" {what}" if what else ""
        if not isinstance(value, list):
            raise self.error(key, f"expected {shape}, got {_kind(value)} {value!r}")
        if length is not None and len(value) != length:
            raise self.error(key, f"expected {shape}, got {len(value)}")
        out = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(float(item)):
                raise self.error(key, f"expected {shape}, entry {i} is {item!r}")
            out.append(float(item))
        return out

    def sub_table(self, key: str, required: bool = True) -> TableReader | None:
        value = self._get(key, required)
        if value is None:
            return None
        path = f"{self.path}.{key}" if self.path else key
        return TableReader(self.file_label, f"[{path}]", value, path)

    def table_array(self, key: str, required: bool = True) -> list[TableReader]:
        value = self._get(key, required)
        if value is None:
            return []
        if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
            raise self.error(key, f"expected an array of tables [[{key}]], got {_kind(value)}")
        path = f"{self.path}.{key}" if self.path else key
        return [TableReader(self.file_label, f"[[{path}]] {i + 1}", v, path) for i, v in enumerate(value)]


def _kind(value: object) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, int | float):
        return "a number"
    return type(value).__name__


def read_toml(path: str | Path) -> tuple[str, TableReader]:
    """Parse ``path``; returns the label used in messages and a reader of the root table."""
    path = Path(path)
    label = path.name
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: is a directory, expected a .toml file") from None
    except UnicodeDecodeError as exc:
        raise ValueError(not_text_message(path, exc)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{label}: not valid TOML: {exc}") from None
    return label, TableReader(label, "", data)


def not_text_message(path: str | Path, exc: UnicodeDecodeError) -> str:
    """One line for a binary (or non-UTF-8) file where a TOML text file is expected."""
    return f"{path}: not a text file (byte {exc.start} is not UTF-8); expected a TOML file, check the path"


# ----------------------------------------------------------------------------- writer


def format_value(value: TomlValue) -> str:
    """One TOML value; floats by ``repr`` (exact round trip)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, Sequence):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _key(key: str) -> str:
    if key and all(c.isalnum() or c in "_-" for c in key) and key.isascii():
        return key
    return json.dumps(key, ensure_ascii=False)


class TomlWriter:
    """Builds a TOML document line by line: ``comment``, ``table``, ``array_table``, ``value``."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def comment(self, text: str) -> None:
        for line in text.splitlines() or [""]:
            self.lines.append(f"# {line}".rstrip())

    def blank(self) -> None:
        if self.lines and self.lines[-1] != "":
            self.lines.append("")

    def table(self, name: str, comment: str = "") -> None:
        self.blank()
        self.lines.append(f"[{name}]" + (f"  # {comment}" if comment else ""))

    def array_table(self, name: str, comment: str = "") -> None:
        self.blank()
        self.lines.append(f"[[{name}]]" + (f"  # {comment}" if comment else ""))

    def value(self, key: str, value: TomlValue, comment: str = "") -> None:
        self.lines.append(f"{_key(key)} = {format_value(value)}" + (f"  # {comment}" if comment else ""))

    def text(self) -> str:
        return "\n".join(self.lines).rstrip() + "\n"
