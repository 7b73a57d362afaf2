"""The rich progress bar of long runs (sweeps, optimisations) on stderr; a no-op when disabled."""

from __future__ import annotations

import time


class ProgressBar:
    """``with ProgressBar(enabled, "cases", total, done) as bar: bar.advance()``.

    Args:
        enabled: False makes every method a no-op (no rich import).
        label: what is counted ("cases", "trials").
        total: items to reach; done: items finished before this run.
        note: text shown after the bar (e.g. the executor kind); `advance(note=...)` replaces it.
        rate: show this run's rate (items/s) and an ETA.
    """

    def __init__(self, enabled: bool, label: str, total: int, done: int = 0, note: str = "", rate: bool = False):
        self.enabled, self.label, self.total, self.done0 = enabled, label, total, done
        self.note, self.rate = note, rate
        self.n = 0

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                       TimeRemainingColumn)

            cols = [TextColumn(f"[bold]{self.label}"), BarColumn(), MofNCompleteColumn()]
            if self.rate:
                cols.append(TextColumn("{task.fields[rate]}"))
            cols.append(TimeElapsedColumn())
            if self.rate:
                cols += [TextColumn("ETA"), TimeRemainingColumn()]
            cols.append(TextColumn("{task.fields[note]}"))
            self._p = Progress(*cols, console=Console(stderr=True), transient=False)
            self._p.__enter__()
            self._task = self._p.add_task(self.label, total=self.total, completed=min(self.done0, self.total),
                                          rate="", note=self.note)
            self._t0 = time.perf_counter()
        return self

    def advance(self, completed: int | None = None, note: str | None = None) -> None:
        """One more item done (or `completed` items in all, when given)."""
        self.n += 1
        if self.enabled:
            kw = {"advance": 1} if completed is None else {"completed": min(completed, self.total)}
            if note is not None:
                kw["note"] = note
            if self.rate:
                kw["rate"] = f"{self.n / max(1e-9, time.perf_counter() - self._t0):.2f} {self.label}/s"
            self._p.update(self._task, **kw)

    def __exit__(self, *exc):
        if self.enabled:
            self._p.__exit__(*exc)
