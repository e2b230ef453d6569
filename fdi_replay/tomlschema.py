"""Reading and checking TOML files: one set of rules for config, robot, scenario and batch files.

* :func:`read_text`, :func:`loads` — a file's text and its parsed tables; every failure
  is one :class:`~fdi_replay.errors.ConfigError` naming the file and, for a syntax
  error, the line and the key being assigned there.
* :func:`check_keys`, :func:`table`, :func:`tables`, :func:`number`, :func:`number_pair`
  — the schema checks. Each takes ``where`` (the file, ``file:line`` when the line is
  known, or a description such as ``"scenario [[fault]] 2"``) and names the key in
  the message: ``<where>: <key>: <problem>``.
* :class:`TomlDoc` — the same checks located at the line of ``[table] key`` in the text.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

from fdi_replay.errors import ConfigError

__all__ = [
    "TomlDoc",
    "check_keys",
    "is_number",
    "loads",
    "number",
    "number_pair",
    "read_text",
    "table",
    "tables",
]


def read_text(path: Path, what: str = "") -> str:
    """The text of ``path``; ``what`` (e.g. ``"--config"``) prefixes the error's file name."""
    label = f"{what} {path}" if what else str(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{label}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{label}: cannot read it: {err}") from None


def loads(text: str, source: str) -> dict[str, Any]:
    """Parse TOML ``text`` read from ``source``; errors name the line and the key."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise _syntax_error(source, text, err) from None
    except RecursionError:
        raise ConfigError(f"{source}: the TOML is nested too deeply") from None
    except ValueError as err:  # an integer of thousands of digits
        raise ConfigError(f"{source}: a value cannot be read ({str(err).split(';')[0]})") from None


def _syntax_error(source: str, text: str, err: tomllib.TOMLDecodeError) -> ConfigError:
    msg = str(err)
    lines = text.splitlines()
    m = re.search(r"at line (\d+), column (\d+)", msg)
    if m:
        line_no = int(m.group(1))
    elif "end of document" in msg:
        line_no = max(len(lines), 1)
    else:
        line_no = 0
    what = re.sub(r"\s*\((at line \d+, column \d+|at end of document)\)", "", msg)
    if not line_no:
        return ConfigError(f"{source}: not valid TOML: {what}")
    key = _key_at(lines, line_no)
    keytxt = f", key {key!r}" if key else ""
    return ConfigError(
        f"{source}:{line_no}: not valid TOML (line {line_no}{keytxt}): {what}; "
        "fix the TOML syntax there"
    )


def _key_at(lines: list[str], line: int) -> str:
    """The key assigned on ``line`` (1-based), or on the nearest line above (multi-line values)."""
    for k in range(min(line, len(lines)), 0, -1):
        km = re.match(r"^\s*[\"']?([A-Za-z0-9_\-.]+)[\"']?\s*=", lines[k - 1])
        if km:
            return km.group(1)
        if re.match(r"^\s*\[", lines[k - 1]):
            break
    return ""


# --- schema checks ------------------------------------------------------------------------


def is_number(value: object) -> bool:
    """A finite int or float (a TOML boolean is not a number)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def check_keys(where: str, data: dict[str, Any], allowed: set[str], prefix: str = "") -> None:
    """Refuse the first key of ``data`` not in ``allowed``, named with ``prefix`` (``robot.``)."""
    for key in data:
        if key not in allowed:
            known = ", ".join(sorted(allowed))
            raise ConfigError(f"{where}: {prefix}{key}: unknown key {key!r}; known: {known}")


def table(where: str, data: dict[str, Any], name: str, *, required: bool = False) -> dict[str, Any]:
    """The table ``[name]`` of ``data`` (``{}`` when absent and not required)."""
    value = data.get(name)
    if value is None:
        if required:
            raise ConfigError(f"{where}: missing table [{name}]")
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: {name}: must be a table [{name}]")
    return value


def tables(where: str, data: dict[str, Any], name: str) -> list[dict[str, Any]]:
    """The array of tables ``[[name]]`` of ``data`` (``[]`` when absent)."""
    value = data.get(name, [])
    if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
        raise ConfigError(f"{where}: {name}: must be an array of tables [[{name}]]")
    return value


def number(
    where: str,
    data: dict[str, Any],
    key: str,
    default: float | None = None,
    *,
    minimum: float | None = None,
    label: str = "",
) -> float:
    """``data[key]`` as a finite float (``default`` when absent; required when ``None``)."""
    name = label or key
    if key not in data:
        if default is None:
            raise ConfigError(f"{where}: missing key {name!r}")
        return default
    value = data[key]
    if not is_number(value):
        raise ConfigError(f"{where}: {name}: must be a finite number, not {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{where}: {name}: must be >= {minimum:g}, not {value!r}")
    return float(value)


def number_pair(
    where: str,
    data: dict[str, Any],
    key: str,
    default: tuple[float, float] | None = None,
    *,
    minimum: float | None = None,
    label: str = "",
) -> tuple[float, float]:
    """``data[key]`` as two finite floats, one per joint (``default`` when absent)."""
    name = label or key
    if key not in data:
        if default is None:
            raise ConfigError(f"{where}: missing key {name!r}")
        return default
    value = data[key]
    if not (isinstance(value, list | tuple) and len(value) == 2 and all(map(is_number, value))):
        raise ConfigError(f"{where}: {name}: must be two numbers, one per joint, not {value!r}")
    if minimum is not None and min(value) < minimum:
        raise ConfigError(f"{where}: {name}: values must be >= {minimum:g}, not {value!r}")
    return float(value[0]), float(value[1])


class TomlDoc:
    """The schema checks of one TOML text, located at the line of ``[table] key``."""

    def __init__(self, source: str, text: str = "") -> None:
        self.source = source
        self.lines = text.splitlines()

    def line_of(self, table: str, key: str) -> int | None:
        """The line (1-based) of ``key`` in ``[table]`` (of the header when ``key`` is empty)."""
        current = ""
        head = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\s*(#.*)?$")
        for no, line in enumerate(self.lines, start=1):
            m = head.match(line)
            if m:
                current = m.group(1).strip("\"' ")
                if not key and current == table:
                    return no
                continue
            if (
                key
                and current == table
                and re.match(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*=", line)
            ):
                return no
        return None

    def where(self, table: str, key: str) -> str:
        """``source:line`` of ``[table] key``, or the source when the line is not known."""
        no = self.line_of(table, key)
        return f"{self.source}:{no}" if no else self.source

    def error(self, table: str, key: str, problem: str) -> ConfigError:
        """``<source:line>: <table.key>: <problem>``."""
        full = f"{table}.{key}" if table and key else (table or key)
        return ConfigError(f"{self.where(table, key)}: {full}: {problem}")

    def check_keys(self, table: str, data: dict[str, Any], allowed: set[str]) -> None:
        """:func:`check_keys` at the unknown key's line."""
        for key in data:
            if key not in allowed:
                check_keys(
                    self.where(table, key), {key: None}, allowed, f"{table}." if table else ""
                )

    def table(self, data: dict[str, Any], name: str, *, required: bool = True) -> dict[str, Any]:
        """:func:`table` at the table's line."""
        return table(self.where("", name) if name in data else self.source, data, name,
                     required=required)  # fmt: skip

    def number(
        self,
        table: str,
        data: dict[str, Any],
        key: str,
        default: float | None = None,
        *,
        minimum: float | None = None,
    ) -> float:
        """:func:`number` at the key's line; a missing one names its table."""
        if key not in data and default is None:
            raise ConfigError(f"{self.source}: [{table}] is missing the key {key!r}")
        return number(self.where(table, key), data, key, default, minimum=minimum,
                      label=f"{table}.{key}")  # fmt: skip

    def pair(
        self,
        table: str,
        data: dict[str, Any],
        key: str,
        default: tuple[float, float],
        *,
        minimum: float | None = None,
    ) -> tuple[float, float]:
        """:func:`number_pair` at the key's line."""
        return number_pair(self.where(table, key), data, key, default, minimum=minimum,
                           label=f"{table}.{key}")  # fmt: skip
