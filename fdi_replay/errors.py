"""The tool's error types: one base class, turned into one line by the CLI.

Each also subclasses the built-in exception a library user would catch for it:
bad options, settings, files' contents, signals and models are ``ValueError``s;
a missing topic or field is a ``LookupError``. (Log read errors stay plain
:class:`FdiReplayError` errors for now: the readers catch ``OSError`` around code that
raises them.)
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "FdiReplayError",
    "InterruptedRunError",
    "LogFormatError",
    "LogReadError",
    "ModelError",
    "SignalError",
    "TopicError",
    "UsageError",
]


class FdiReplayError(Exception):
    """Base of every error the tool raises on purpose.

    The message is one line that says what is wrong, where (file, topic, joint)
    and, where possible, what the user can do. The CLI prints it as
    ``fdi-replay: error: <message>`` and exits with :attr:`exit_code`.
    """

    exit_code: int = 2


class UsageError(FdiReplayError, ValueError):
    """A command-line option or setting is out of range or inconsistent."""


class ConfigError(FdiReplayError, ValueError):
    """A TOML config or robot file is malformed (names file, line and key)."""


class LogReadError(FdiReplayError, OSError):
    """A log cannot be opened or read (missing, empty, truncated, corrupt); an ``OSError``."""


class LogFormatError(LogReadError):
    """The file or folder is not a log format the tool recognises."""


class TopicError(FdiReplayError, LookupError):
    """Requested topics or fields are missing or ambiguous in the log."""


class SignalError(FdiReplayError, ValueError):
    """Signals are unusable: too few samples, joints missing, bad values."""


class ModelError(FdiReplayError, ValueError):
    """The robot model is inconsistent with the log or with itself."""


class InterruptedRunError(FdiReplayError):
    """The user interrupted the run (Ctrl-C)."""

    exit_code = 130
