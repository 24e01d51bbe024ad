"""Typed exceptions of the library; only the CLI turns them into one-line messages and exit codes."""

from __future__ import annotations

from pathlib import Path


class SgmosError(Exception):
    """Base class of every expected error (bad input, refused store, bad checkpoint)."""


class InputError(SgmosError):
    """A user-supplied file or folder is missing or malformed: names the path and the problem."""

    def __init__(self, path: str | Path | None, problem: str) -> None:
        self.path = None if path is None else Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path is not None else problem)


class ConfigError(SgmosError):
    """An option or configuration value is invalid (unknown sensor, bad range, ...)."""


class MissingExtraError(ConfigError):
    """An optional dependency is not installed: names the extra that installs it."""

    def __init__(self, what: str, extra: str) -> None:
        self.extra = extra
        super().__init__(f'{what} needs an optional dependency: pip install "sgmos-tools[{extra}]"')


class StoreError(InputError):
    """A sequence store cannot be opened, written or resumed as asked."""


class CheckpointError(InputError):
    """A checkpoint is unreadable, untrusted, of an unknown version or missing keys."""


class TaskError(SgmosError):
    """A task of a distributed run kept failing (its worker died) after every retry allowed."""


class StoreDamagedError(StoreError):
    """A file a store promises is missing, cut short, garbled or of the wrong shape; ``rebuild`` is the command
    that writes it again (so the one-line message tells the user what to run)."""

    def __init__(self, path: str | Path | None, problem: str, rebuild: str | None = None) -> None:
        self.rebuild = rebuild
        super().__init__(path, f"{problem}; rebuild: {rebuild}" if rebuild else problem)
        self.problem = problem


class StoreLockedError(StoreError):
    """Another process is writing the store (it holds the store's lock); ``pid`` is the holder's, when known."""

    def __init__(self, path: str | Path, problem: str, pid: int | None = None) -> None:
        self.pid = pid
        super().__init__(path, problem)
