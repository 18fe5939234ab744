"""Speed and memory targets of ``uav-hier bench``, printed beside each figure (never asserted).

Each target names a record (``bench``, ``num_uavs``; any backend unless given), a comparison
and a threshold; :func:`annotate` adds ``record["target"]``, e.g. ``">= 100k (M = 1000): met"``.
A threshold may be another record of the same run (``env_step_cpu`` at M = 3000 against
the M = 300 figure: flat per-UAV cost) with a fallback when that record is absent.
Sources: the first speed targets at M = 30 and issue 14 (swarms of 1000+ UAVs); the current figure
beside each target, and the command that measures it, are in docs/benchmarks.md.
"""

from __future__ import annotations

import resource
import sys
from dataclasses import dataclass


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far [MB] (``getrusage`` ``ru_maxrss``)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 2**20 if sys.platform == "darwin" else rss / 1024.0  # bytes on macOS, KiB on Linux


@dataclass(frozen=True)
class Target:
    """``value op threshold`` for the record ``bench`` at ``num_uavs`` (``backend`` None: any).

    :ivar same_run_m: if set, the threshold is the value of the same bench at this M in the
        same run, and ``threshold`` is the fallback when that record is absent.
    """

    bench: str
    num_uavs: int
    op: str  # ">=" or "<="
    threshold: float
    backend: str | None = None
    same_run_m: int | None = None
    source: str = ""


TARGETS = (
    Target("sim_step", 30, ">=", 300e3, "dyn", source="M = 30"),
    Target("sim_step_cpu", 1000, ">=", 300e3, "dyn", source="issue 14"),
    Target("sim_step", 30, ">=", 3e3, "pybullet", source="M = 30"),
    Target("radio_step", 30, ">=", 200e3, source="M = 30"),
    Target("env_step", 30, ">=", 20e3, "dyn", source="M = 30"),
    Target("env_step_cpu", 1000, ">=", 100e3, "dyn", source="issue 14"),
    # flat per-UAV cost: M = 3000 at least the M = 300 figure (101k: the measurement),
    # from windows the two M measured in turns (a drifting host skews M measured one after the other)
    Target("env_step_cpu_best", 3000, ">=", 101e3, "dyn", same_run_m=300, source="issue 14"),
    Target("cognition_overhead_threshold", 30, "<=", 10.0, source="M = 30"),
    Target("cognition_overhead_threshold", 1000, "<=", 15.0, source="issue 14"),
)


def _fmt(v: float) -> str:
    if abs(v) >= 1e6:
        return f"{v / 1e6:.3g}M"
    if abs(v) >= 1e3:
        return f"{v / 1e3:.3g}k"
    return f"{v:.3g}"


def annotate(records: list[dict], targets=TARGETS) -> list[dict]:
    """Add ``"target"`` (text with met / missed) to every record a target names; returns ``records``."""
    for t in targets:
        for r in records:
            backend = str(r.get("backend", ""))
            if r.get("bench") != t.bench or r.get("num_uavs") != t.num_uavs:
                continue
            if t.backend is not None and backend.split(",")[0] != t.backend:
                continue
            thr, what = t.threshold, ""
            if t.same_run_m is not None:
                ref = [q for q in records if q.get("bench") == t.bench and q.get("num_uavs") == t.same_run_m
                       and q.get("backend") == r.get("backend")]
                if ref:
                    thr, what = float(ref[0]["value"]), f" (M = {t.same_run_m} here)"
                else:
                    what = f" (M = {t.same_run_m} in the issue)"
            v = float(r["value"])
            met = v >= thr if t.op == ">=" else v <= thr
            r["target"] = f"{t.op} {_fmt(thr)}{what}: {'met' if met else 'MISSED'}"
    return records
