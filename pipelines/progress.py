"""Progress reporting for pipelines: a protocol, a null object for library use and tests, a rich display."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:  # rich loads only when a bar is shown
    from rich.console import Console
    from rich.progress import Progress as RichBar
    from rich.progress import ProgressColumn, TaskID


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
    def __init__(self, bar: RichBar, task_id: TaskID) -> None:
        self._bar, self._id = bar, task_id

    def advance(self, n: int = 1) -> None:
        self._bar.advance(self._id, n)

    def set_total(self, total: int | None) -> None:
        self._bar.update(self._id, total=total)


class RichProgress:
    """A rich progress bar per stage with items/s and ETA, on stderr; logs go above the bars."""

    def __init__(self, console: Console | None = None, *, disable: bool = False) -> None:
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


def _speed_column(unit: str) -> ProgressColumn:
    """A rich column showing items per second (scans/s, messages/s)."""
    from rich.progress import ProgressColumn
    from rich.progress import Task as BarTask
    from rich.text import Text

    class SpeedColumn(ProgressColumn):
        def render(self, task: BarTask) -> Text:
            speed = task.finished_speed or task.speed
            return Text(f"  - {unit}/s" if speed is None else f"{speed:6.1f} {unit}/s", style="cyan")

    return SpeedColumn()
