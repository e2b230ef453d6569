"""Per-log settings of a batch: ``[[logs]]`` tables of ``--config`` and ``<stem>.fdi.toml``.

A batch's settings are those of ``--config`` and the command line; a log may add
its own, from (later wins):

1. every ``[[logs]]`` table of the ``--config`` file whose ``match`` glob (a
   string or a list) matches the log — a pattern matches the log's path from the
   right, so ``"panda_*.mcap"`` matches any such file and ``"arm/*.bag"`` those
   in a folder ``arm``; ``"**"`` is not needed;
2. ``<stem>.fdi.toml`` beside the log (``X.fdi.toml`` beside a bag folder ``X/``),
   with the same keys as a ``--config`` file.

Options given on the command line still win over both. Output options (``out``,
``formats``, ``export``, ...) are the batch's, not a log's, and are refused here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from fnmatch import fnmatch
from pathlib import Path, PurePath
from typing import Any

from fdi_replay.config import Settings, config_from_mapping
from fdi_replay.errors import ConfigError
from fdi_replay.tomlschema import loads, read_text

__all__ = [
    "BESIDE_SUFFIX",
    "LogRule",
    "apply_overrides",
    "beside_path",
    "load_batch_config",
    "log_overrides",
]

#: suffix of the per-log settings file beside a log
BESIDE_SUFFIX = ".fdi.toml"
#: settings that belong to the whole batch
_BATCH_ONLY = ("out", "formats", "report", "export", "quiet", "fail_on_fault")


@dataclass(frozen=True)
class LogRule:
    """One ``[[logs]]`` table: glob patterns and the settings for the logs they match."""

    patterns: tuple[str, ...]
    values: dict[str, Any]
    source: str

    def matches(self, log: Path) -> bool:
        """Whether a pattern matches ``log`` (as given, or resolved) from the right."""
        given = PurePath(log)
        full = PurePath(log.resolve())
        return any(
            given.match(p) or full.match(p) or fnmatch(given.as_posix(), p) for p in self.patterns
        )


def _read_toml(path: Path, what: str) -> tuple[dict[str, Any], str]:
    text = read_text(path, what)
    return loads(text, str(path)), text


def _per_log(raw: Mapping[str, Any], source: str, text: str, base: Path) -> dict[str, Any]:
    values = config_from_mapping(raw, source=source, text=text, base=base)
    bad = [k for k in _BATCH_ONLY if k in values]
    if bad:
        raise ConfigError(
            f"{source}: {', '.join(bad)} apply to the whole batch, not to one log; set them on "
            "the command line or at the top of --config"
        )
    return values


def load_batch_config(path: str | Path) -> tuple[dict[str, Any], list[LogRule]]:
    """A batch ``--config``: its top-level settings and its ``[[logs]]`` rules."""
    path = Path(path)
    raw, text = _read_toml(path, "--config")
    tables = raw.pop("logs", [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ConfigError(f"{path}: 'logs' must be [[logs]] tables, each with a match glob")
    top = config_from_mapping(raw, source=str(path), text=text)
    rules = []
    for k, table in enumerate(tables, 1):
        body = dict(table)
        match = body.pop("match", None)
        patterns = (match,) if isinstance(match, str) else match
        if (
            not isinstance(patterns, list | tuple)
            or not patterns
            or not all(isinstance(p, str) and p for p in patterns)
        ):
            raise ConfigError(
                f"{path}: [[logs]] table {k} needs match = a glob or a list of globs, "
                'e.g. match = "panda_*.mcap"'
            )
        source = f"{path} [[logs]] table {k}"
        rules.append(LogRule(tuple(patterns), _per_log(body, source, "", path.parent), source))
    return top, rules


def beside_path(log: Path) -> Path:
    """``<stem>.fdi.toml`` beside ``log`` (for a bag folder ``X/``: ``X.fdi.toml``)."""
    from fdi_replay.fleet.discover import log_stem

    return log.with_name(log_stem(log) + BESIDE_SUFFIX)


def log_overrides(log: Path, rules: Sequence[LogRule]) -> tuple[dict[str, Any], list[str]]:
    """The per-log settings of ``log`` (matching rules, then its beside file) and their sources."""
    merged: dict[str, Any] = {}
    sources: list[str] = []
    layers = [(r.values, r.source) for r in rules if r.matches(log)]
    side = beside_path(log)
    if side.is_file():
        raw, text = _read_toml(side, "settings file")
        layers.append((_per_log(raw, str(side), text, side.parent), str(side)))
    for values, source in layers:
        for key, value in values.items():
            if key == "stages":
                stages = dict(merged.get("stages", {}))
                for table, entries in value.items():
                    stages[table] = {**stages.get(table, {}), **entries}
                merged["stages"] = stages
            else:
                merged[key] = value
        sources.append(source)
    return merged, sources


def apply_overrides(
    settings: Settings, overrides: Mapping[str, Any], locked: frozenset[str] | set[str]
) -> Settings:
    """``settings`` with ``overrides`` applied, except the keys given on the command line."""
    values = {k: v for k, v in overrides.items() if k not in locked}
    if not values:
        return settings
    stages = values.pop("stages", None)
    if stages:
        merged = {t: dict(v) for t, v in settings.stages.items()}
        for table, entries in stages.items():
            merged[table] = {**merged.get(table, {}), **entries}
        values["stages"] = merged
    return replace(settings, **values).validate()
