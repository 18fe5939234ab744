"""Synthetic run / multirun directories in the runner's layout (docs/outputs.md).

For tests and for trying the analysis without training: the tables are whatever the
caller passes (or seeded noise), the layout is exactly what ``uav-hier train`` writes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, Mapping, Optional, Sequence

import numpy as np
import pandas as pd
import yaml

EPISODE_COLUMNS = ("run_id", "method", "seed", "num_uavs", "num_tbs", "phase", "episode", "global_step",
                   "sim_time_s", "uav", "transport_reward", "survival_steps", "comm_reward", "ho_prob",
                   "handovers", "collision", "crash_cause", "truncated", "reached_target", "mean_rate_mbps",
                   "final_dist_m", "scalar_return", "llm_calls", "llm_failures", "llm_mean_latency_s",
                   "alpha_1", "alpha_2", "alpha_3")


def episode_table(metrics: Mapping[str, Sequence[float]], *, method: str, seed: int, num_uavs: int, num_tbs: int,
                  phase: str, run_id: str = "run") -> pd.DataFrame:
    """An episodes.csv / eval.csv table whose metric columns are ``metrics`` (equal lengths)."""
    n = len(next(iter(metrics.values())))
    rng = np.random.default_rng(seed)
    table = {
        "run_id": run_id, "method": method, "seed": seed, "num_uavs": num_uavs, "num_tbs": num_tbs,
        "phase": phase, "episode": np.arange(n), "global_step": np.arange(n) * 10, "sim_time_s": np.arange(n) * 0.5,
        "uav": np.arange(n) % num_uavs, "handovers": 0, "collision": 0, "crash_cause": "none", "truncated": 1,
        "reached_target": 0, "mean_rate_mbps": 10.0, "final_dist_m": rng.uniform(0, 100, n), "scalar_return": 0.0,
        "llm_calls": 0, "llm_failures": 0, "llm_mean_latency_s": np.nan, "alpha_1": 0.77, "alpha_2": 0.08,
        "alpha_3": 0.15,
    }
    for key in ("transport_reward", "survival_steps", "comm_reward", "ho_prob"):
        table[key] = rng.normal(size=n)
    for key, values in metrics.items():
        if len(values) != n:
            raise ValueError(f"episode_table: metrics[{key!r}] has length {len(values)}, expected {n}")
        table[key] = np.asarray(values)
    return pd.DataFrame(table, columns=list(EPISODE_COLUMNS))


def write_run(run_dir: Path | str, *, method: str, num_uavs: int, num_tbs: int, seed: int,
              episodes: Optional[pd.DataFrame] = None, eval: Optional[pd.DataFrame] = None,
              status: Optional[str] = "completed", error: str = "", overrides: Optional[Sequence[str]] = None,
              dt_s: float = 0.05, method_extra: Optional[Mapping] = None, train: Optional[Mapping] = None,
              config_extra: Optional[Mapping] = None) -> Path:
    """Write one run directory; ``eval=None`` leaves eval.csv out (an unfinished job).
    ``method_extra`` / ``train``: more ``method.*`` / ``train.*`` keys of the saved config;
    ``config_extra``: more top-level groups, e.g. ``{"radio": {"cross_tier_interference": True}}``."""
    run_dir = Path(run_dir)
    (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
    cfg = {"method": {"name": method, **dict(method_extra or {})}, "scenario": {"num_uavs": num_uavs, "num_tbs": num_tbs},
           "physics": {"dt_s": dt_s}, "seed": seed, **({"train": dict(train)} if train else {})}
    for group, values in dict(config_extra or {}).items():
        cfg[group] = {**cfg.get(group, {}), **dict(values)} if isinstance(values, Mapping) else values
    (run_dir / ".hydra" / "config.yaml").write_text(yaml.safe_dump(cfg))
    if overrides is None:
        overrides = [f"method={method}", f"scenario.num_uavs={num_uavs}", f"scenario.num_tbs={num_tbs}", f"seed={seed}"]
    (run_dir / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(list(overrides)))
    if episodes is not None:
        episodes.to_csv(run_dir / "episodes.csv", index=False)
    if eval is not None:
        eval.to_csv(run_dir / "eval.csv", index=False)
    if status is not None:
        (run_dir / "job_status.json").write_text(json.dumps({"status": status, **({"error": error} if error else {})}))
    return run_dir


def write_multirun(sweep_dir: Path | str, sweeper_params: Mapping[str, str], task_overrides: Sequence[str] = ()) -> Path:
    """Write a multirun directory's ``multirun.yaml`` (the job directories are added by :func:`write_run`)."""
    sweep_dir = Path(sweep_dir)
    sweep_dir.mkdir(parents=True, exist_ok=True)
    cfg: Dict = {"hydra": {"sweeper": {"params": dict(sweeper_params)}, "overrides": {"task": list(task_overrides)}}}
    (sweep_dir / "multirun.yaml").write_text(yaml.safe_dump(cfg))
    return sweep_dir


def job_dirname(overrides: Sequence[str]) -> str:
    """Hydra's ``override_dirname`` of a job (``key=value`` joined by commas, sorted)."""
    return ",".join(sorted(overrides))


def write_trajectory(run_dir: Path | str, *, num_steps: int = 200, num_uavs: int = 4, num_tbs: int = 4,
                     dt_s: float = 0.05, seed: int = 0, airspace_m: Sequence[float] = (1000.0, 1000.0, 300.0),
                     haps_altitude_m: float = 20000.0) -> Path:
    """Write an ``eval_trajectory.npz``: straight flights to targets, slot 0 crashes by separation
    half-way through (and respawns with a new mission), serving node = nearest TBS (or HAPS)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    size = np.asarray(airspace_m, dtype=float)
    spawn = rng.uniform(0.1, 0.9, (num_uavs, 3)) * size
    target = rng.uniform(0.1, 0.9, (num_uavs, 3)) * size
    frac = np.linspace(0.0, 1.0, num_steps)[:, None, None]
    pos = spawn[None] + frac * (target - spawn)[None]  # (T, M, 3)
    targets = np.repeat(target[None], num_steps, axis=0)
    crashed = np.zeros((num_steps, num_uavs), dtype=bool)
    separation = np.zeros_like(crashed)
    half = num_steps // 2
    crashed[half, 0] = separation[half, 0] = True
    new_spawn, new_target = rng.uniform(0.1, 0.9, 3) * size, rng.uniform(0.1, 0.9, 3) * size
    rest = np.linspace(0.0, 1.0, num_steps - half - 1)[:, None]
    pos[half + 1:, 0] = new_spawn + rest * (new_target - new_spawn)
    targets[half + 1:, 0] = new_target
    tbs = np.column_stack([rng.uniform(0, 1, (num_tbs, 2)) * size[:2], np.full(num_tbs, 25.0)])
    nodes = np.vstack([tbs, [[size[0] / 2, size[1] / 2, haps_altitude_m]]]) if num_tbs else \
        np.array([[size[0] / 2, size[1] / 2, haps_altitude_m]])
    if num_tbs:
        d = np.linalg.norm(pos[:, :, None, :2] - tbs[None, None, :, :2], axis=3)  # (T, M, B)
        serving = np.where(d.min(axis=2) < 300.0, d.argmin(axis=2), num_tbs)
    else:
        serving = np.zeros((num_steps, num_uavs), dtype=int)
    names = np.array([f"TBS-{i + 1}" for i in range(num_tbs)] + ["HAPS"])
    path = run_dir / "eval_trajectory.npz"
    np.savez(path, pos_m=pos, target_m=targets, serving=serving.astype(np.int64), crashed=crashed,
             separation=separation, node_pos_m=nodes, node_names=names, dt_s=np.float64(dt_s))
    return path
