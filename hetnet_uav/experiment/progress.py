"""Running metrics of the last flights and their display: a rich bar on a TTY, log lines otherwise."""

from __future__ import annotations

import sys
import time
from collections import deque
from typing import Iterable, Mapping

import numpy as np

#: (episode column, label) shown in the bar / log lines, averaged over the last ``window`` flights.
SHOWN = (("transport_reward", "tran"), ("survival_steps", "surv"), ("comm_reward", "WR"),
         ("ho_prob", "HO"), ("collision", "coll"))


class RunningStats:
    """Means of episode columns over the last ``window`` finished flights, and the episode rate."""

    def __init__(self, window: int = 200):
        self.buf = {k: deque(maxlen=window) for k, _ in SHOWN}
        self.episodes = 0
        self._t0 = time.perf_counter()
        self._ep0 = 0

    def add(self, rows: Iterable[Mapping]) -> None:
        for row in rows:
            self.episodes += 1
            for k in self.buf:
                v = row.get(k)
                if v is not None:
                    self.buf[k].append(float(v))

    def means(self) -> dict[str, float]:
        return {k: float(np.mean(v)) for k, v in self.buf.items() if v}

    def episodes_per_s(self) -> float:
        dt = time.perf_counter() - self._t0
        return (self.episodes - self._ep0) / dt if dt > 0 else 0.0

    def summary(self) -> str:
        m = self.means()
        parts = [f"{label}={m[k]:.3g}" for k, label in SHOWN if k in m]
        return f"{self.episodes} ep ({self.episodes_per_s():.1f} ep/s) " + " ".join(parts)


class ProgressReporter:
    """Shows training progress in UAV steps.

    :param total: total UAV steps of the run; :param start: UAV steps already done (resume).
    :param mode: ``auto`` (bar on a TTY, else log), ``bar``, ``log``, ``none``.
    :param log_every_s: wall-clock interval of log lines.
    """

    def __init__(self, total: int, start: int = 0, mode: str = "auto", log_every_s: float = 10.0,
                 title: str = "train", stream=None):
        self.total, self.start, self.title = int(total), int(start), title
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        self.mode, self.log_every_s = mode, float(log_every_s)
        self._bar = self._task = None
        self._last = 0.0
        self._t0 = time.perf_counter()

    def __enter__(self):
        if self.mode == "bar":
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TimeRemainingColumn(), TextColumn("{task.fields[stats]}"),
                                 console=Console(file=self.stream), transient=False)
            self._bar.__enter__()
            self._task = self._bar.add_task(self.title, total=self.total, completed=self.start, stats="")
        return self

    def update(self, done: int, stats: RunningStats, force: bool = False) -> None:
        now = time.perf_counter()
        if self.mode == "bar":
            if force or now - self._last >= 0.25:
                self._bar.update(self._task, completed=done, stats=stats.summary())
                self._last = now
        elif self.mode == "log" and (force or now - self._last >= self.log_every_s):
            rate = (done - self.start) / max(now - self._t0, 1e-9)
            print(f"[{self.title}] {done}/{self.total} UAV steps ({100.0 * done / max(self.total, 1):.1f}%, "
                  f"{rate:.0f} steps/s) {stats.summary()}", file=self.stream, flush=True)
            self._last = now

    def message(self, text: str) -> None:
        if self.mode == "none":
            return
        if self._bar is not None:
            self._bar.console.print(text)
        else:
            print(text, file=self.stream, flush=True)

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)
            self._bar = None
