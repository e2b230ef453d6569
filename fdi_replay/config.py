"""Analysis settings, from the command line and from a TOML config (``--config``).

A config file uses the command-line option names as keys (``-`` or ``_``), at top
level or in an ``[analyze]`` table, plus three optional tables whose keys go
straight to the stages' own settings objects::

    scheme = "adapt-detect"        # or ["nominal", "adaptive"], or "all"
    robot = "pendubot"
    K = 50.0                       # one value, or one per joint: [50.0, 40.0]
    gamma = 0.01                   # Γ_α (and Γ_p unless gamma_p is given)
    gamma_p = 0.0                  # Γ_p alone
    calibrate = [0.0, 2.0]         # or "0:2"
    [signals]                      # → fdi_replay.io.SignalOptions
    [velocity]                     # → fdi_replay.differentiate (window, order, cutoff_hz)
    [observer]                     # → fdi_replay.observers.ObserverSettings
    [detect]                       # → fdi_replay.detect.DetectSettings

Options given on the command line win over the file. :func:`to_toml` writes the
effective settings back in this form, so a report's snippet repeats its run.
A malformed file raises :class:`~fdi_replay.errors.ConfigError` naming the file,
the line and the key.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from fdi_replay.errors import ConfigError, UsageError
from fdi_replay.results import SCHEMES
from fdi_replay.tomlschema import loads, read_text
from fdi_replay.tomlw import toml_key, toml_value

__all__ = [
    "STAGE_TABLES",
    "Settings",
    "config_from_mapping",
    "load_config",
    "parse_floats",
    "parse_joint_map",
    "parse_schemes",
    "parse_window",
    "settings_from",
    "settings_from_mapping",
    "to_toml",
]

#: config tables handed to the stages' own settings objects.
STAGE_TABLES = ("signals", "velocity", "observer", "detect")


@dataclass
class Settings:
    """Effective settings of one analysis. ``None`` means "the stage's default"."""

    # which analysis
    scheme: tuple[str, ...] = ("adapt-detect",)
    robot: str = "pendubot"
    K: tuple[float, ...] | None = None
    gamma: tuple[float, ...] | None = None
    gamma_p: float | None = None
    theta0_scale: float | None = None
    threshold: tuple[float, ...] | None = None
    calibrate: tuple[float, float] | None = None
    truth: str | None = None
    # reading the log
    position_topic: str | None = None
    command_topic: str | None = None
    joints: tuple[str, ...] | None = None
    joint_map: dict[str, str] = field(default_factory=dict)
    time: str | None = None
    start: float | None = None
    end: float | None = None
    rate: float | None = None
    #: analyse the log in pieces of this many seconds (0: whole; None: by its size)
    piece: float | None = None
    velocity: str | None = None
    msg_dir: str | None = None
    strict: bool = False
    #: read budgets raised by the user (``NAME=N`` texts, see fdi_replay/budgets.py)
    budget: tuple[str, ...] = ()
    # outputs
    report: bool = False
    formats: tuple[str, ...] = ()
    out: str = "reports"
    export: str | None = None
    fail_on_fault: bool = False
    quiet: bool = False
    # extra keys for the stages' settings objects ([signals], [observer], [detect])
    stages: dict[str, dict[str, Any]] = field(default_factory=dict)

    def validate(self) -> Settings:
        """Check ranges; raise UsageError with one line naming the option."""
        for s in self.scheme:
            if s not in SCHEMES:
                raise UsageError(f"--scheme: unknown scheme {s!r}; choose from {_scheme_choices()}")
        if not self.scheme:
            raise UsageError(f"--scheme: no scheme given; choose from {_scheme_choices()}")
        _positive("--K", self.K, strict=True)
        _positive("--gamma", self.gamma, strict=False)
        if self.gamma_p is not None and not (math.isfinite(self.gamma_p) and self.gamma_p >= 0):
            raise UsageError(f"--gamma-p must be >= 0, got {self.gamma_p}")
        _positive("--threshold", self.threshold, strict=True)
        if self.theta0_scale is not None and not (
            math.isfinite(self.theta0_scale) and self.theta0_scale > 0
        ):
            raise UsageError(f"--theta0-scale must be > 0, got {self.theta0_scale}")
        if self.rate is not None and not (math.isfinite(self.rate) and self.rate > 0):
            raise UsageError(f"--rate must be a positive number of Hz, got {self.rate}")
        if self.piece is not None and not (math.isfinite(self.piece) and self.piece >= 0):
            raise UsageError(
                f"--piece must be 0 (the whole log at once) or a positive number of seconds, "
                f"got {self.piece}"
            )
        _sane_ranges(self)
        from fdi_replay import budgets

        for text in self.budget:
            budgets.parse(text)
        for name, v in (("--start", self.start), ("--end", self.end)):
            if v is not None and not math.isfinite(v):
                raise UsageError(f"{name} must be a finite number of seconds, got {v}")
        if self.start is not None and self.end is not None and self.start >= self.end:
            raise UsageError(
                f"--start {self.start:g} s is not before --end {self.end:g} s; swap them"
            )
        if self.calibrate is not None:
            a, b = self.calibrate
            if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
                raise UsageError(
                    f"--calibrate {a:g}:{b:g}: need 0 <= start < end seconds, e.g. --calibrate 0:2"
                )
        if self.time is not None and self.time not in ("header", "log"):
            raise UsageError(f"--time must be 'header' or 'log', got {self.time!r}")
        for key in self.stages:
            if key not in STAGE_TABLES:
                raise UsageError(f"unknown settings table [{key}]; use {', '.join(STAGE_TABLES)}")
        return self

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples as lists), ``None`` values dropped."""
        d = asdict(self)
        stages = d.pop("stages")
        out: dict[str, Any] = {}
        for k, v in d.items():
            if v is None:
                continue
            out[k] = list(v) if isinstance(v, tuple) else v
        for k, v in stages.items():
            if v:
                out[k] = dict(v)
        return out


def _scheme_choices() -> str:
    return ", ".join((*SCHEMES, "all"))


#: largest values that can be meant (beyond them the observers overflow or the grid
#: cannot be held): K in 1/s, Γ gains, θ̂(0) scale, thresholds in N·m, rate in Hz
SANE_MAX: dict[str, float] = {
    "--K": 1e5,
    "--gamma": 1e3,
    "--gamma-p": 1e3,
    "--theta0-scale": 10.0,
    "--threshold": 1e6,
    "--rate": 1e6,
}


def _sane_ranges(s: Settings) -> None:
    """Refuse values that cannot be meant (see :data:`SANE_MAX`)."""
    given: list[tuple[str, tuple[float, ...] | None]] = [
        ("--K", s.K),
        ("--gamma", s.gamma),
        ("--gamma-p", None if s.gamma_p is None else (s.gamma_p,)),
        ("--theta0-scale", None if s.theta0_scale is None else (s.theta0_scale,)),
        ("--threshold", s.threshold),
        ("--rate", None if s.rate is None else (s.rate,)),
    ]
    for option, values in given:
        top = SANE_MAX[option]
        for v in values or ():
            if v > top:
                raise UsageError(f"{option} must be at most {top:g}, got {v:g}")


def _positive(option: str, values: tuple[float, ...] | None, *, strict: bool) -> None:
    if values is None:
        return
    for v in values:
        bad = not math.isfinite(v) or (v <= 0 if strict else v < 0)
        if bad:
            need = "> 0" if strict else ">= 0"
            raise UsageError(f"{option} must be {need} (one value or one per joint), got {v:g}")


# --- parsing of option values (shared by the CLI and the config file) ------------------


def parse_floats(option: str, value: Any) -> tuple[float, ...]:
    """``"50"``, ``"50,40"``, ``50`` or ``[50, 40]`` → floats."""
    items: list[Any]
    if isinstance(value, str):
        items = [x for x in value.replace(" ", "").split(",") if x]
    elif isinstance(value, list | tuple):
        items = list(value)
    else:
        items = [value]
    out = []
    for x in items:
        if isinstance(x, bool):
            raise UsageError(f"{option}: expected a number, got {x!r}")
        try:
            out.append(float(x))
        except (TypeError, ValueError):
            raise UsageError(f"{option}: expected a number or a comma list, got {x!r}") from None
    if not out:
        raise UsageError(f"{option}: no value given")
    return tuple(out)


def parse_schemes(value: Any) -> tuple[str, ...]:
    """``"all"``, ``"nominal,adaptive"`` or a list → scheme names (validated)."""
    items = value.split(",") if isinstance(value, str) else list(value)
    out: list[str] = []
    for raw in items:
        s = str(raw).strip().lower().replace("_", "-")
        if s in ("adapt-and-detect", "adaptdetect"):
            s = "adapt-detect"
        if s == "all":
            return tuple(SCHEMES)
        if s not in SCHEMES:
            raise UsageError(f"--scheme: unknown scheme {raw!r}; choose from {_scheme_choices()}")
        if s not in out:
            out.append(s)
    return tuple(out)


def parse_window(option: str, value: Any) -> tuple[float, float]:
    """``"0:2"`` or ``[0, 2]`` → (0.0, 2.0) seconds."""
    parts = value.split(":") if isinstance(value, str) else list(value)
    if len(parts) != 2:
        raise UsageError(f"{option}: expected START:END in seconds, e.g. 0:2, got {value!r}")
    try:
        a, b = float(parts[0]), float(parts[1])
    except (TypeError, ValueError):
        raise UsageError(f"{option}: expected START:END in seconds, got {value!r}") from None
    return a, b


def parse_joint_map(value: Any) -> dict[str, str]:
    """``"a=b,c=d"`` or a TOML table → {model joint name: joint name in the log}."""
    if isinstance(value, Mapping):
        return {str(k): str(v) for k, v in value.items()}
    out: dict[str, str] = {}
    for raw in str(value).split(","):
        item = raw.strip()
        if not item:
            continue
        src, sep, dst = item.partition("=")
        if not sep or not src.strip() or not dst.strip():
            raise UsageError(f"--joint-map: expected MODEL=LOG pairs, got {item!r}")
        out[src.strip()] = dst.strip()
    return out


def _parse_joints(value: Any) -> tuple[str, ...]:
    items = value.split(",") if isinstance(value, str) else list(value)
    return tuple(str(x).strip() for x in items if str(x).strip())


def _as_bool(option: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    raise UsageError(f"{option}: expected true or false, got {value!r}")


def _as_float(option: str, value: Any) -> float:
    if isinstance(value, bool):
        raise UsageError(f"{option}: expected a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{option}: expected a number, got {value!r}") from None


def _as_texts(option: str, value: Any) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list | tuple) or not all(isinstance(x, str) for x in items):
        raise UsageError(f"{option}: expected NAME=N text(s), got a {type(value).__name__}")
    return tuple(items)


def _as_str(option: str, value: Any) -> str:
    if not isinstance(value, str):
        raise UsageError(f"{option}: expected a string, got {value!r}")
    return value


def _formats(value: Any) -> tuple[str, ...]:
    from fdi_replay.report import parse_formats

    return parse_formats(value if isinstance(value, str) else [str(v) for v in value])


#: key → converter of a raw value (from argparse text or TOML) into the Settings field.
_CONVERT: dict[str, Any] = {
    "scheme": parse_schemes,
    "robot": lambda v: _as_str("--robot", v),
    "K": lambda v: parse_floats("--K", v),
    "gamma": lambda v: parse_floats("--gamma", v),
    "gamma_p": lambda v: _as_float("--gamma-p", v),
    "theta0_scale": lambda v: _as_float("--theta0-scale", v),
    "threshold": lambda v: parse_floats("--threshold", v),
    "calibrate": lambda v: parse_window("--calibrate", v),
    "truth": lambda v: _as_str("--truth", v),
    "position_topic": lambda v: _as_str("--position-topic", v),
    "command_topic": lambda v: _as_str("--command-topic", v),
    "joints": _parse_joints,
    "joint_map": parse_joint_map,
    "time": lambda v: _as_str("--time", v),
    "start": lambda v: _as_float("--start", v),
    "end": lambda v: _as_float("--end", v),
    "rate": lambda v: _as_float("--rate", v),
    "piece": lambda v: _as_float("--piece", v),
    "velocity": lambda v: _as_str("--velocity", v),
    "msg_dir": lambda v: _as_str("--msg-dir", v),
    "strict": lambda v: _as_bool("--strict", v),
    "budget": lambda v: _as_texts("--budget", v),
    "report": lambda v: _as_bool("--report", v),
    "formats": _formats,
    "out": lambda v: _as_str("--out", v),
    "export": lambda v: _as_str("--export", v),
    "fail_on_fault": lambda v: _as_bool("--fail-on-fault", v),
    "quiet": lambda v: _as_bool("--quiet", v),
}
_ALIASES = {"format": "formats", "k": "K", "Gamma": "gamma", "theta0-scale": "theta0_scale"}


def _key(raw: str) -> str:
    k = _ALIASES.get(raw, raw)
    k = k.replace("-", "_")
    return _ALIASES.get(k, k)


# --- TOML ------------------------------------------------------------------------------


def _line_of(text: str, key: str, table: str | None = None) -> int:
    """Line number (1-based) where ``key`` is assigned (in ``[table]`` when given)."""
    current: str | None = None
    pattern = re.compile(r"^\s*[\"']?(?P<k>[A-Za-z0-9_\-]+)[\"']?\s*=")
    header = re.compile(r"^\s*\[(?P<t>[^\]]+)\]")
    variants = {key, key.replace("_", "-")}
    for n, line in enumerate(text.splitlines(), start=1):
        h = header.match(line)
        if h:
            current = h.group("t").strip()
            continue
        m = pattern.match(line)
        if m and m.group("k") in variants and (table is None or current == table):
            return n
    return 0


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a TOML config into ``{field: value}`` (validated; see module docstring)."""
    path = Path(path)
    text = read_text(path, "--config")
    raw = loads(text, str(path))
    out = config_from_mapping(raw, source=str(path), text=text)
    try:  # ranges too (negative K, start after end): named by the file's line and key
        settings_from(out, {})
    except UsageError as err:
        raise _range_error(path, text, str(err)) from None
    return out


def _range_error(path: Path, text: str, message: str) -> ConfigError:
    """A settings error located at the key it names (``--K must be ...`` → line of ``K``)."""
    m = re.match(r"--([A-Za-z0-9\-]+)", message)
    key = _key(m.group(1)) if m else ""
    line = _line_of(text, key) if key else 0
    if not line:
        return ConfigError(f"{path}: {message}")
    return ConfigError(f"{path}: line {line}, key {key!r}: {message}")


def config_from_mapping(
    raw: Mapping[str, Any],
    *,
    source: str = "settings",
    text: str = "",
    base: str | Path | None = None,
) -> dict[str, Any]:
    """Validate a mapping of settings (a parsed TOML or JSON object) into ``{field: value}``.

    ``source`` names it in errors (with the line of a key when ``text`` is the file's
    text). With ``base``, relative paths (``truth``, ``out``, ``export`` and a robot
    file) are taken relative to that folder.
    """
    body = dict(raw)
    analyze = body.pop("analyze", None)
    if isinstance(analyze, dict):
        body = {**analyze, **body}
    out: dict[str, Any] = {}
    stages: dict[str, dict[str, Any]] = {}

    def where(raw_key: str) -> str:
        line = _line_of(text, raw_key) if text else 0
        return f"{source}: line {line}, key {raw_key!r}" if line else f"{source}: key {raw_key!r}"

    for raw_key, value in body.items():
        key = _key(str(raw_key))
        if key in STAGE_TABLES and (key != "velocity" or isinstance(value, dict)):
            if not isinstance(value, dict):
                raise ConfigError(f"{where(raw_key)}: expected a table [{key}]")
            stages[key] = {str(k): v for k, v in value.items()}
            continue
        if key not in _CONVERT:
            near = difflib.get_close_matches(key, [*_CONVERT, *STAGE_TABLES], n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ConfigError(f"{where(raw_key)}: unknown setting{hint}")
        try:
            out[key] = _CONVERT[key](value)
        except UsageError as err:
            detail = str(err).split(": ", 1)[-1]
            raise ConfigError(f"{where(raw_key)}: {detail}") from None
    if base is not None:
        _resolve_paths(out, Path(base))
    if stages:
        out["stages"] = stages
    return out


def _resolve_paths(values: dict[str, Any], base: Path) -> None:
    for key in ("truth", "out", "export", "msg_dir"):
        v = values.get(key)
        if isinstance(v, str) and v and not Path(v).is_absolute():
            values[key] = str(base / v)
    robot = values.get("robot")
    if isinstance(robot, str) and not Path(robot).is_absolute() and (base / robot).is_file():
        values["robot"] = str(base / robot)


def settings_from_mapping(
    mapping: Mapping[str, Any], *, source: str = "settings", base: str | Path | None = None
) -> Settings:
    """Settings from a mapping of option names (as in a config file), validated."""
    return settings_from(config_from_mapping(mapping, source=source, base=base), {})


def settings_from(config: Mapping[str, Any], given: Mapping[str, Any]) -> Settings:
    """Settings from a config and the explicitly given command-line values (which win)."""
    values: dict[str, Any] = {}
    names = {f.name for f in fields(Settings)}
    for source in (config, given):
        for k, v in source.items():
            if k not in names:
                raise UsageError(f"unknown setting {k!r}")
            if k == "stages":
                merged = dict(values.get("stages", {}))
                for table, entries in v.items():
                    merged[table] = {**merged.get(table, {}), **entries}
                values["stages"] = merged
            else:
                values[k] = v
    return Settings(**values).validate()


def to_toml(settings: Mapping[str, Any], *, header: str = "") -> str:
    """Settings as a TOML snippet that :func:`load_config` reads back.

    Top-level scalars first, then one table per nested mapping; ``None`` values
    are left out (they mean "the default").
    """
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    tables: list[tuple[str, Mapping[str, Any]]] = []
    for k, v in settings.items():
        if v is None:
            continue
        if isinstance(v, Mapping) and k != "joint_map":
            tables.append((str(k), v))
            continue
        lines.append(f"{toml_key(k)} = {toml_value(v)}")
    for name, table in tables:
        lines.append("")
        lines.append(f"[{toml_key(name)}]")
        for k, v in table.items():
            if v is None:
                continue
            if isinstance(v, Mapping):
                lines.append(f"{toml_key(k)} = {toml_value(dict(v))}")
            else:
                lines.append(f"{toml_key(k)} = {toml_value(v)}")
    return "\n".join(lines) + "\n"
