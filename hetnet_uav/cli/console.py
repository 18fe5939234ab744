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


def eval_metrics(run_dir: Path, name: str = "eval.csv") -> tuple[int, dict[str, float]]:
    """(rows, column means) of ``eval.csv`` (or another evaluation file ``name``); (0, {}) when it is
    missing or empty."""
    path = run_dir / name
    if not path.is_file() or path.stat().st_size == 0:
        return 0, {}
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (ValueError, OSError):
        return 0, {}
    return len(df), {k: float(df[k].mean()) for k, _, _ in METRICS if k in df and len(df)}


def _csv_llm(path: Path) -> tuple[int, int]:
    """(llm_calls, llm_failures) summed over an evaluation file's rows (0, 0 when unreadable)."""
    import pandas as pd

    try:
        df = pd.read_csv(path, usecols=["llm_calls", "llm_failures"])
    except (ValueError, OSError):
        return 0, 0
    return int(df.llm_calls.sum()), int(df.llm_failures.sum())


def job_summary(command: str, run_dir: Path, wall_s: float, llm: bool, hints: bool = True,
                eval_csv: str | None = None) -> list[str]:
    """The closing lines of a train / eval job: the four metrics, LLM failures, where things are.
    Every path is quoted for the shell where it needs it (pasting a line's command runs it)."""
    from hetnet_uav.experiment.checkpoint import sh

    run_dir = Path(run_dir).resolve()
    name = Path(eval_csv).name if eval_csv else "eval.csv"
    n, means = eval_metrics(run_dir, name)
    if n:
        metrics = ", ".join(f"{label} {fmt.format(means[k])}" for k, label, fmt in METRICS if k in means)
        head = f"uav-hier {command}: done in {fmt_duration(wall_s)}; eval over {n} flights: {metrics}"
    else:
        head = f"uav-hier {command}: done in {fmt_duration(wall_s)}; no evaluation rows"
    if llm and name != "eval.csv":  # another setting's evaluation is not in the run's transcript: its rows
        calls, fails = _csv_llm(run_dir / name)
        head += f"; edge-LLM failures/calls in this evaluation: {fails}/{calls}"
    elif llm:
        counts = llm_counts(run_dir)
        tiers = ", ".join(f"{t} {f}/{c}" for t, (c, f) in sorted(counts.items())) or "no calls"
        head += f"; LLM failures/calls: {tiers}"
    lines = [head]
    if n:
        lines.append(f"  wrote {sh(run_dir / name)}")
    lines.append(f"  run dir: {sh(run_dir)}")
    if hints:  # a sweep's end names the sweep directory instead
        here = sh(run_dir)
        lines.append(f"  next: uav-hier figures {here}   uav-hier render run_dir={here} gif=true")
    return lines


#: Exit code of the last ``-m`` sweep (set by :class:`SweepConsole` at its end; None: no sweep ran).
SWEEP_EXIT: int | None = None

#: Outcomes that count as a failed sweep job (exit 5), and as a degraded one (exit 4).
FAILED_OUTCOMES = ("failed", "refused", "interrupted", "unknown")


def sweep_exit_code(outcomes: dict[str, int]) -> int:
    """0 when every job completed; 5 when any failed, was refused or is unaccounted for; else 4 when
    any completed degraded (LLM calls failed or were skipped) — docs/outputs.md."""
    if any(outcomes.get(k, 0) for k in FAILED_OUTCOMES):
        return 5
    if outcomes.get("completed_degraded", 0):
        return 4
    return 0


class SweepConsole(Callback):
    """Prints the absolute sweep directory at the start of ``-m`` and a job count at its end."""

    def __init__(self) -> None:
        self._t0 = time.perf_counter()
        self._dir: Path | None = None

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        import shutil

        from hetnet_uav.experiment.checkpoint import sh

        self._t0 = time.perf_counter()
        self._dir = Path(str(config.hydra.sweep.dir)).expanduser().resolve()
        # outcomes of an earlier sweep into this directory are not this one's
        shutil.rmtree(self._dir / ".job_outcomes", ignore_errors=True)
        launcher = str(config.hydra.launcher.get("_target_", "?")).rsplit(".", 1)[-1]
        n_jobs = config.hydra.launcher.get("n_jobs", None)
        par = f", {n_jobs} at a time" if n_jobs is not None else ""
        say(f"uav-hier: sweep dir {sh(self._dir)} ({launcher}{par})")
        sys.stdout.flush()

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        """Count this sweep's job outcomes (``.job_outcomes/<job>.json``, written by each job, also
        by one refused before it wrote ``job_status.json``) and set :data:`SWEEP_EXIT`."""
        global SWEEP_EXIT
        from hetnet_uav.experiment.checkpoint import sh

        if self._dir is None:
            return
        status: dict[str, int] = {}
        bad: list[str] = []
        for f in sorted((self._dir / ".job_outcomes").glob("*.json"), key=lambda p: int(p.stem)
                        if p.stem.isdigit() else -1):
            try:
                rec = json.loads(f.read_text())
                s = str(rec.get("status", "unknown"))
            except (ValueError, OSError, AttributeError):
                rec, s = {}, "unknown"
            status[s] = status.get(s, 0) + 1
            if s not in ("completed",):
                bad.append(f"{s}: {sh(rec.get('dir', f.stem))}")
        if not status:  # no job recorded an outcome (jobs that cannot write here): count their status files
            for f in sorted(self._dir.glob("*/job_status.json")):
                try:
                    st = str(json.loads(f.read_text()).get("status", "unknown"))
                except (ValueError, OSError, AttributeError):
                    st = "unknown"
                status[st] = status.get(st, 0) + 1
        code = sweep_exit_code(status)
        SWEEP_EXIT = code
        counts = ", ".join(f"{v} {k}" for k, v in sorted(status.items())) or "no job status"
        tail = f"; exit {code}" if code else ""
        say(f"uav-hier: sweep done in {fmt_duration(time.perf_counter() - self._t0)}: {counts}{tail}")
        for line in bad[:5]:
            say(f"  {line}")
        if len(bad) > 5:
            say(f"  ... and {len(bad) - 5} more (each job's job_status.json)")
        say(f"  sweep dir: {sh(self._dir)}")
        say(f"  next: uav-hier figures {sh(self._dir)}")
