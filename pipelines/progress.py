"""Progress reporting for pipelines: a protocol, a null object for library use and tests, a rich display."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Protocol


class Task(Protocol):
    def advance(self, n: int = 1) -> None: ...

    def set_total(self, total: int | None) -> None: ...


class Progress(Protocol):
    """Where a pipeline reports its stages; ``task`` opens a bar for one stage."""

    def task(
        self, description: str, total: int | None = None, unit: str = "scans"
    ) -> contextlib.AbstractContextManager[Task]: ...

    def log(self, message: str) -> None: ...


class _NullTask:
    def advance(self, n: int = 1) -> None:
        pass

    def set_total(self, total: int | None) -> None:
        pass


class NullProgress:
    """Reports nothing: the default for library calls and tests."""

    @contextlib.contextmanager
    def task(self, description: str, total: int | None = None, unit: str = "scans") -> Iterator[Task]:
        yield _NullTask()

    def log(self, message: str) -> None:
        pass


class _RichTask:
    def __init__(self, bar: object, task_id: int) -> None:
        self._bar, self._id = bar, task_id

    def advance(self, n: int = 1) -> None:
        self._bar.advance(self._id, n)  # type: ignore[attr-defined]

    def set_total(self, total: int | None) -> None:
        self._bar.update(self._id, total=total)  # type: ignore[attr-defined]


class RichProgress:
    """A rich progress bar per stage with items/s and ETA, on stderr; logs go above the bars."""

    def __init__(self, console: object | None = None, *, disable: bool = False) -> None:
        from rich.console import Console

        self.console = console or Console(stderr=True)
        self.disable = disable

    @contextlib.contextmanager
    def task(self, description: str, total: int | None = None, unit: str = "scans") -> Iterator[Task]:
        from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
        from rich.progress import Progress as RichBar

        columns = (
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            _speed_column(unit),
            TimeElapsedColumn(),
            TextColumn("eta"),
            TimeRemainingColumn(),
        )
        with RichBar(*columns, console=self.console, disable=self.disable) as bar:
            yield _RichTask(bar, bar.add_task(description, total=total))

    def log(self, message: str) -> None:
        self.console.print(message)


def _speed_column(unit: str) -> object:
    """A rich column showing items per second (scans/s, messages/s)."""
    from rich.progress import ProgressColumn
    from rich.text import Text

    class SpeedColumn(ProgressColumn):
        def render(self, task):  # type: ignore[no-untyped-def]
            speed = task.finished_speed or task.speed
            return Text(f"  - {unit}/s" if speed is None else f"{speed:6.1f} {unit}/s", style="cyan")

    return SpeedColumn()
