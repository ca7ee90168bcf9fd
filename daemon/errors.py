"""Errors that name what was wrong and where.

``InputError`` (and its kinds) is bad input from a user: a config file, a mission file,
a scenario, sensor bytes. The CLI turns it into exit code 2 with its message; it never
becomes a traceback.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

_MISSING = object()


class PathguardError(Exception):
    """Base of pathguard's own errors."""


@dataclass(eq=False)
class InputError(PathguardError):
    """Bad user input: ``source`` (file), ``where`` (key path, item index or byte offset)."""

    source: str | Path
    where: str
    problem: str

    def __post_init__(self) -> None:
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f": {self.where}" if self.where else ""
        return f"{self.source}{where}: {self.problem}"


class ConfigError(InputError):
    """A configuration file that cannot be used."""


class MissionFileError(InputError):
    """A mission file (.plan or .waypoints) that cannot be used."""


class ScenarioError(InputError):
    """A simulator scenario file that cannot be used."""


class NotAvailableError(PathguardError):
    """A command or feature that this build does not provide."""


def found_expected(value: object, expected: str) -> str:
    """The standard phrasing of a type or range error."""
    return f"found {value!r}, expected {expected}"


def first_cause(exc: BaseException) -> BaseException:
    """The error a TaskGroup wrapped (its first leaf), or ``exc`` itself: what a person should read."""
    while isinstance(exc, BaseExceptionGroup) and exc.exceptions:
        exc = exc.exceptions[0]
    return exc
