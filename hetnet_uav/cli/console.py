"""What the CLI tells the user: where a run / sweep is, and a one-line summary at the end.

``SweepConsole`` is a Hydra callback (``hydra.callbacks.console`` in ``conf/config.yaml``):
it prints the sweep directory when a ``-m`` sweep starts and a count of finished / failed
jobs when it ends. ``job_summary`` is the final line of one ``train`` / ``eval`` job.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

#: (eval.csv column, label, format) of the final summary: the paper's four metrics.
METRICS = (("transport_reward", "transport", "{:.3g}"), ("survival_steps", "survival", "{:.0f} steps"),
           ("comm_reward", "comm", "{:.3g} Mbps"), ("ho_prob", "HO", "{:.3g}/step"))


def say(text: str) -> None:
    """One line on stdout (flushed: the user sees it at once, also under joblib / SLURM)."""
    print(text, flush=True)


def fmt_duration(seconds: float) -> str:
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def llm_counts(run_dir: Path) -> dict[str, tuple[int, int]]:
    """``{tier: (calls, failures)}`` from ``llm_transcript.jsonl`` (empty without an LLM tier)."""
    from hetnet_uav.cognition.transcript import read_transcript, segments

    path = run_dir / "llm_transcript.jsonl"
    out: dict[str, list[int]] = {}
    if not path.is_file() and not segments(path):
        return {}
    for rec in read_transcript(path):  # rotated gzip segments too
        c = out.setdefault(str(rec.get("tier", "?")), [0, 0])
        c[0] += 1
        c[1] += int(bool(rec.get("failure")))
    return {k: (v[0], v[1]) for k, v in out.items()}


def eval_metrics(run_dir: Path) -> tuple[int, dict[str, float]]:
    """(rows, column means) of ``eval.csv``; (0, {}) when it is missing or empty."""
    path = run_dir / "eval.csv"
    if not path.is_file() or path.stat().st_size == 0:
        return 0, {}
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (ValueError, OSError):
        return 0, {}
    return len(df), {k: float(df[k].mean()) for k, _, _ in METRICS if k in df and len(df)}


def job_summary(command: str, run_dir: Path, wall_s: float, llm: bool, hints: bool = True) -> list[str]:
    """The closing lines of a train / eval job: the four metrics, LLM failures, where things are."""
    run_dir = Path(run_dir).resolve()
    n, means = eval_metrics(run_dir)
    if n:
        metrics = ", ".join(f"{label} {fmt.format(means[k])}" for k, label, fmt in METRICS if k in means)
        head = f"uav-hier {command}: done in {fmt_duration(wall_s)}; eval over {n} flights: {metrics}"
    else:
        head = f"uav-hier {command}: done in {fmt_duration(wall_s)}; no evaluation rows"
    if llm:
        counts = llm_counts(run_dir)
        tiers = ", ".join(f"{t} {f}/{c}" for t, (c, f) in sorted(counts.items())) or "no calls"
        head += f"; LLM failures/calls: {tiers}"
    lines = [head]
    if n:
        lines.append(f"  wrote {run_dir / 'eval.csv'}")
    lines.append(f"  run dir: {run_dir}")
    if hints:  # a sweep's end names the sweep directory instead
        lines.append(f"  next: uav-hier figures {run_dir}   uav-hier render run_dir={run_dir} gif=true")
    return lines


class SweepConsole(Callback):
    """Prints the absolute sweep directory at the start of ``-m`` and a job count at its end."""

    def __init__(self) -> None:
        self._t0 = time.perf_counter()
        self._dir: Path | None = None

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        self._t0 = time.perf_counter()
        self._dir = Path(str(config.hydra.sweep.dir)).expanduser().resolve()
        launcher = str(config.hydra.launcher.get("_target_", "?")).rsplit(".", 1)[-1]
        n_jobs = config.hydra.launcher.get("n_jobs", None)
        par = f", {n_jobs} at a time" if n_jobs is not None else ""
        say(f"uav-hier: sweep dir {self._dir} ({launcher}{par})")
        sys.stdout.flush()

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        if self._dir is None:
            return
        status: dict[str, int] = {}
        for f in sorted(self._dir.glob("*/job_status.json")):
            try:
                s = str(json.loads(f.read_text()).get("status", "unknown"))
            except (ValueError, OSError):
                s = "unknown"
            status[s] = status.get(s, 0) + 1
        counts = ", ".join(f"{v} {k}" for k, v in sorted(status.items())) or "no job status"
        say(f"uav-hier: sweep done in {fmt_duration(time.perf_counter() - self._t0)}: {counts}")
        say(f"  sweep dir: {self._dir}")
        say(f"  next: uav-hier figures {self._dir}")
