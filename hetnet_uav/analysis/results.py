"""Compact results sets: what a reproduction keeps in the repository (``results/<set>/``).

A *results set* is a directory with ``results_set.json`` (the set's name, profile, command,
grids) and one *entry* per run, ``runs/<key>/``:

- ``config.yaml``: the run's resolved config (``run_config.yaml`` of the run directory);
- ``meta.json``: key, setting, status, provenance (commit, command, dates, wall time),
  budget, the job's overrides; written last, with ``"complete": true``;
- ``curve.csv``: the learning curve in :data:`CURVE_BINS` bins of training progress
  (UAV transitions / budget): per bin and paper metric the mean and count of episodes.csv
  rows (learned methods only; references do not train);
- ``eval.csv``: the evaluation rows, columns :data:`EVAL_COLUMNS` only, floats to 6 digits.

:func:`export_run` writes an entry from a run directory; :func:`load_results` reads a set
into the same :class:`RunSet` the figures draw from run directories, so ``uav-hier figures
results/<set>`` needs no run directory. Sizes: docs/reproduce.md.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Dict, List, Mapping, Optional

import numpy as np
import pandas as pd

from .loading import AnalysisInputError, RunRecord, RunSet, _read_run, flatten_config

#: The file that makes a directory a results set.
SET_FILE = "results_set.json"
#: Learning-curve bins per run (over training progress 0 … 1).
CURVE_BINS = 50
#: episodes.csv metrics kept in the bins (the paper's four and the collision rate).
CURVE_METRICS = ("transport_reward", "survival_steps", "comm_reward", "ho_prob", "collision")
#: eval.csv columns kept in an entry (the rest of a run's eval.csv stays in its run directory).
EVAL_COLUMNS = (
    "seed",
    "episode",
    "uav",
    "transport_reward",
    "survival_steps",
    "comm_reward",
    "ho_prob",
    "handovers",
    "collision",
    "crash_cause",
    "truncated",
    "reached_target",
    "mean_rate_mbps",
    "over_quota_frac",
    "llm_calls",
    "llm_failures",
)
ENTRY_FILES = ("config.yaml", "meta.json", "curve.csv", "eval.csv")


def is_results_set(path: os.PathLike | str) -> bool:
    return (Path(path) / SET_FILE).is_file()


def learning_curve_bins(
    episodes: pd.DataFrame, budget_vector_steps: float, bins: int = CURVE_BINS
) -> pd.DataFrame:
    """Bin a run's training episodes by training progress.

    Args:
        episodes: episodes.csv rows (``global_step``: vector steps at the episode's end).
        budget_vector_steps: the run's budget in vector steps (``total_uav_steps / M``): the
            progress of a row is ``global_step / budget_vector_steps``, clipped to [0, 1].
        bins: number of equal bins over [0, 1].

    Returns:
        One row per bin: ``bin, progress`` (bin centre, fraction of training), ``count`` (rows),
        and ``<metric>_mean`` for each of :data:`CURVE_METRICS` present (NaN in an empty bin).
    """
    edges = np.linspace(0.0, 1.0, bins + 1)
    out = pd.DataFrame({"bin": np.arange(bins), "progress": 0.5 * (edges[:-1] + edges[1:])})
    if episodes.empty or "global_step" not in episodes.columns or budget_vector_steps <= 0:
        out["count"] = 0
        for m in CURVE_METRICS:
            out[f"{m}_mean"] = np.nan
        return out
    progress = np.clip(episodes["global_step"].to_numpy(dtype=float) / float(budget_vector_steps), 0.0, 1.0)
    idx = np.minimum((progress * bins).astype(int), bins - 1)
    out["count"] = np.bincount(idx, minlength=bins)
    for m in CURVE_METRICS:
        if m not in episodes.columns:
            continue
        v = pd.to_numeric(episodes[m], errors="coerce").to_numpy(dtype=float)
        ok = np.isfinite(v)
        s = np.bincount(idx[ok], weights=v[ok], minlength=bins)
        c = np.bincount(idx[ok], minlength=bins)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[f"{m}_mean"] = np.where(c > 0, s / np.maximum(c, 1), np.nan)
    return out


def _round_frame(df: pd.DataFrame, digits: int = 6) -> pd.DataFrame:
    df = df.copy()
    for c in df.columns:
        if pd.api.types.is_float_dtype(df[c]):
            df[c] = df[c].map(lambda x: float(f"{x:.{digits}g}") if np.isfinite(x) else x)
    return df


def _write_json_atomic(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True, default=str) + "\n")
    os.replace(tmp, path)


def export_run(
    run_dir: os.PathLike | str,
    entry_dir: os.PathLike | str,
    provenance: Optional[Mapping] = None,
    key: Optional[str] = None,
) -> Path:
    """Write the results entry of a finished run directory (see the module docstring).

    Args:
        run_dir: a complete run directory (eval.csv with rows).
        entry_dir: the entry to write, e.g. ``results/quick/runs/<key>`` (replaced if present).
        provenance: ``commit``, ``command``, ``overrides``, ``started``, ``finished``,
            ``wall_time_s`` … as the driver recorded them; merged over ``<run_dir>/provenance.json``.
        key: the run key (default: the entry directory's name).

    Returns:
        ``entry_dir``.

    Raises:
        AnalysisInputError: the run is not complete (its status and reason in one line).
    """
    run_dir, entry_dir = Path(run_dir), Path(entry_dir)
    record = _read_run(run_dir, base=run_dir)
    if not record.complete:
        raise AnalysisInputError(f"{run_dir}: not exported: {record.status} ({record.reason})")
    prov: Dict = {}
    pfile = run_dir / "provenance.json"
    if pfile.is_file():
        prov.update(json.loads(pfile.read_text()))
    prov.update(dict(provenance or {}))
    tmp = entry_dir.with_name(entry_dir.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    cfg_src = run_dir / "run_config.yaml"
    if not cfg_src.is_file():
        cfg_src = run_dir / ".hydra" / "config.yaml"
    shutil.copyfile(cfg_src, tmp / "config.yaml")
    budget = record.budget_uav_steps
    if budget is not None:
        curve = learning_curve_bins(record.episodes, budget / max(record.num_uavs, 1))
        _round_frame(curve).to_csv(tmp / "curve.csv", index=False)
    ev = record.eval[[c for c in EVAL_COLUMNS if c in record.eval.columns]]
    _round_frame(ev).to_csv(tmp / "eval.csv", index=False)
    status = (
        json.loads((run_dir / "job_status.json").read_text())
        if (run_dir / "job_status.json").is_file()
        else {}
    )
    meta = {
        "key": key or entry_dir.name,
        "method": record.method,
        "num_uavs": record.num_uavs,
        "num_tbs": record.num_tbs,
        "seed": record.seed,
        "dt_s": record.dt_s,
        "t_max_steps": record.t_max_steps,
        "budget_uav_steps": budget,
        "profile": record.profile,
        "status": status.get("status", "completed"),
        "degraded": record.degraded,
        "train_episodes": int(len(record.episodes)),
        "eval_rows": int(len(record.eval)),
        "provenance": prov,
        "complete": True,
    }
    _write_json_atomic(tmp / "meta.json", meta)
    if entry_dir.exists():
        shutil.rmtree(entry_dir)
    os.replace(tmp, entry_dir)
    return entry_dir


def read_entry_meta(entry_dir: os.PathLike | str) -> Optional[dict]:
    """``meta.json`` of a complete entry, or None (absent, unreadable or not complete)."""
    path = Path(entry_dir) / "meta.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not (isinstance(meta, dict) and meta.get("complete") is True):
        return None
    if not all((Path(entry_dir) / f).is_file() for f in ("config.yaml", "eval.csv")):
        return None
    return meta


def read_set(results_dir: os.PathLike | str) -> dict:
    path = Path(results_dir) / SET_FILE
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise AnalysisInputError(f"{path}: unreadable results set file ({type(exc).__name__})") from exc


def write_set(results_dir: os.PathLike | str, data: Mapping) -> Path:
    Path(results_dir).mkdir(parents=True, exist_ok=True)
    path = Path(results_dir) / SET_FILE
    _write_json_atomic(path, dict(data))
    return path


def load_results(results_dir: os.PathLike | str) -> RunSet:
    """Read a results set into a :class:`RunSet` (records with ``bins``, ``config`` and
    ``provenance``; ``episodes`` empty). Jobs the set's grids list without a complete entry
    are reported in :attr:`RunSet.missing`."""
    from omegaconf import OmegaConf

    root = Path(results_dir)
    info = read_set(root)
    runs: List[RunRecord] = []
    skipped: List[str] = []
    runs_dir = root / "runs"
    for entry in sorted(runs_dir.iterdir()) if runs_dir.is_dir() else []:
        if not entry.is_dir() or entry.name.endswith(".partial"):
            continue
        meta = read_entry_meta(entry)
        if meta is None:
            skipped.append(f"{entry}: incomplete results entry")
            continue
        try:
            cfg = OmegaConf.to_container(OmegaConf.load(entry / "config.yaml"), resolve=False)
            ev = pd.read_csv(entry / "eval.csv")
            bins = pd.read_csv(entry / "curve.csv") if (entry / "curve.csv").is_file() else pd.DataFrame()
        except Exception as exc:  # noqa: BLE001 - one entry, not the set
            skipped.append(f"{entry}: unreadable ({type(exc).__name__})")
            continue
        rec = RunRecord(
            path=entry,
            name=entry.name,
            method=str(meta["method"]),
            num_uavs=int(meta["num_uavs"]),
            num_tbs=int(meta["num_tbs"]),
            seed=int(meta["seed"]),
            dt_s=float(meta.get("dt_s") or "nan"),
            status="complete",
            degraded=str(meta.get("degraded") or ""),
            overrides=list(meta.get("provenance", {}).get("overrides", [])),
            budget_uav_steps=meta.get("budget_uav_steps"),
            profile=str(meta.get("profile") or ""),
            t_max_steps=meta.get("t_max_steps"),
            eval=ev,
        )
        rec.bins = bins
        rec.config = flatten_config(cfg)
        rec.provenance = dict(meta.get("provenance", {}))
        runs.append(rec)
    if not runs:
        raise AnalysisInputError(f"{root}: results set without any complete entry")
    have = {r.name for r in runs}
    missing = [f"{root}: {k}" for k in info.get("jobs", []) if k not in have]
    return RunSet(runs=runs, missing=missing, skipped=skipped, sources=[root])
