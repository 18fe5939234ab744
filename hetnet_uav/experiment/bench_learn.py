"""``uav-hier bench learn``: train methods at a budget profile and read them against the references.

For every method and seed it runs the whole ``uav-hier train`` job (``experiment.runner``:
training, then the greedy evaluation on ``train.eval_seeds``) and rolls the reference
policies out on the same scenario and evaluation seeds. It prints one table: per method and
reference the per-flight means of reached target, transport reward, survival, comm reward, HO
probability and collisions; the learned method's ratios to ``scripted``; and its reached
fraction in each third of training (a learning curve must not regress late).

Records: ``{"bench": "<method> <metric>", "backend": <profile>, "num_uavs", "value", "unit"}``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from hetnet_uav.learn.reference_bench import METRICS, evaluate_references, summarize

TABLE = ("reached", "transport", "survival", "comm", "ho_prob", "collision", "over_quota")


def _rows(csv_path: Path) -> list[dict]:
    import pandas as pd

    return pd.read_csv(csv_path).to_dict("records") if csv_path.is_file() else []


def train_and_read(method: str, profile: str, num_uavs: int, seed: int, out_dir: Path,
                   extra: Sequence[str] = ()) -> tuple[list[dict], list[dict], object]:
    """Run one training job into ``out_dir``; return its eval rows, training rows and config."""
    from hetnet_uav.config import compose
    from hetnet_uav.experiment.runner import run_experiment

    cfg = compose([f"method={method}", f"train={profile}", f"scenario.num_uavs={int(num_uavs)}", f"seed={int(seed)}",
                   *extra])
    out_dir.mkdir(parents=True, exist_ok=True)
    run_experiment(cfg, out_dir)
    return _rows(out_dir / "eval.csv"), _rows(out_dir / "episodes.csv"), cfg


def thirds(rows: list[dict], key: str = "reached_target") -> list[float]:
    """Mean of ``key`` over the first, middle and last third of the training flights."""
    if len(rows) < 3:
        return [float("nan")] * 3
    parts = np.array_split(np.asarray([r[key] for r in rows], dtype=float), 3)
    return [float(p.mean()) for p in parts]


def run(methods: Sequence[str] = ("ddqn",), profile: str = "quick", num_uavs: int = 20, seeds: Sequence[int] = (0,),
        out: str | None = None, quick: bool = False) -> list[dict]:
    """Train ``methods`` x ``seeds`` at ``profile``; records as in the module doc.

    ``quick``: profile ``smoke`` (a pipeline check, not a learning result). ``out``: keep the
    run directories under this folder (default: a temporary one, deleted afterwards).
    """
    if quick:
        profile = "smoke"
    units = {short: unit for short, _, unit in METRICS}
    records: list[dict] = []

    def rec(name: str, value: float, unit: str) -> None:
        records.append({"bench": name, "backend": profile, "num_uavs": int(num_uavs), "value": float(value),
                        "unit": unit})

    tmp = None if out else tempfile.TemporaryDirectory(prefix="uav-hier-bench-learn-")
    root = Path(out) if out else Path(tmp.name)
    try:
        cfg = None
        learned: dict[str, list[dict]] = {}
        curves: dict[str, list[list[float]]] = {}
        for method in methods:
            for seed in seeds:
                ev, tr, cfg = train_and_read(method, profile, num_uavs, seed, root / f"{method}_s{seed}")
                learned.setdefault(method, []).extend(ev)
                curves.setdefault(method, []).append(thirds(tr))
        eval_seeds = list(cfg.train.eval_seeds) if cfg is not None else [1000]
        duration = float(cfg.train.eval_duration_s) if cfg is not None else 60.0
        refs = evaluate_references([f"scenario.num_uavs={int(num_uavs)}"], seeds=eval_seeds, duration_s=duration)
        table = {**learned, **refs}
        stats = {name: summarize(rows) for name, rows in table.items()}
        for name, st in stats.items():
            for short in TABLE:
                rec(f"{name} {short}", st[short], units[short])
        scripted = stats["scripted"]
        for method in learned:
            for short in ("reached", "collision", "comm", "ho_prob"):
                ref = scripted[short]
                rec(f"{method} {short} / scripted", st_ratio(stats[method][short], ref), "ratio")
            c = np.asarray(curves[method], dtype=float)
            mean_thirds = [float(np.nanmean(col)) if np.isfinite(col).any() else float("nan") for col in c.T]
            for k, label in enumerate(("1st", "2nd", "3rd")):
                rec(f"{method} train reached, {label} third", mean_thirds[k], "fraction of flights")
    finally:
        if tmp is not None:
            tmp.cleanup()
    return records


def st_ratio(value: float, ref: float) -> float:
    """``value / ref``; inf when ``ref`` is 0 and ``value`` is not, 1 when both are 0."""
    if ref == 0:
        return 1.0 if value == 0 else float("inf")
    return value / ref
