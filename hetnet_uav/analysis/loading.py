"""Read run and multirun directories written by ``uav-hier train`` (schema: docs/outputs.md).

A *run directory* holds ``.hydra/config.yaml`` and the CSVs; a *multirun directory* holds
``multirun.yaml`` and one run directory per job. :func:`load_runs` accepts any mix of them,
or a folder above them (e.g. ``multirun/``), and returns a :class:`RunSet`: every run with
its setting (method, M, B, seed), status and CSV tables, plus the jobs a sweep expected but
that never got a directory. A run is *complete* when it has ``eval.csv`` (the runner writes
it last); a job without it failed or is still running, and is named in
:meth:`RunSet.problems`, never silently dropped.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, List, Optional, Sequence, Tuple

import pandas as pd

from hetnet_uav.config.errors import UserError

#: Columns of episodes.csv / eval.csv that the figures and tables read.
REQUIRED_COLUMNS = ("episode", "transport_reward", "survival_steps", "comm_reward", "ho_prob")

#: Folders of a run directory that never contain other runs (not searched).
_SKIP_DIRS = {"checkpoints", "tb", "figures", ".submitit", "__pycache__"}

#: How deep below a given directory run directories are searched for.
MAX_SEARCH_DEPTH = 5

#: Config keys that say how a job was run, not what it computed (never part of a run key).
RUN_NOISE_KEYS = ("run_dir", "resume", "overwrite", "train.progress", "train.tensorboard", "train.device",
                  "train.torch_threads", "train.log_every_s", "train.save_replay_buffer",
                  "train.eval_trajectory", "train.checkpoint_every_uav_steps")


def is_noise_key(key: str) -> bool:
    return key in RUN_NOISE_KEYS or key.startswith("hydra.")


def flatten_config(cfg, prefix: str = "") -> dict:
    """``{"a.b.c": value}`` of a nested dict (lists kept as values)."""
    out: dict = {}
    for k, v in (cfg or {}).items():
        if isinstance(v, dict):
            out.update(flatten_config(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


class AnalysisInputError(UserError, ValueError):
    """A directory given to the analysis is empty, missing or not a hetnet-uav run. One line;
    the CLI prints it without a traceback (a :class:`hetnet_uav.config.UserError`)."""


@dataclass
class RunRecord:
    """One run directory (one job of a sweep).

    Attributes:
        path: the run directory.
        name: its path relative to the directory it was found under (the job name).
        method, num_uavs, num_tbs, seed: the setting, from ``.hydra/config.yaml``.
        dt_s: control period T_fast [s] (``physics.dt_s``), the unit of ``survival_steps``.
        status: ``complete`` (eval.csv present and readable), ``failed`` (the job reported an
            error, or its CSVs are unreadable), ``incomplete`` (no eval.csv: still running,
            killed, or crashed before writing it), or ``duplicate`` (another complete run has
            the same method, M, B and seed; the newest is kept).
        reason: one line saying why the run is not complete ("" when complete).
        degraded: for a complete run whose job ended ``completed_degraded`` (LLM calls failed or
            were skipped by the circuit breaker), one line with the per-tier counts; "" otherwise.
            Such a run is drawn, and listed by :meth:`RunSet.problems`.
        overrides: the job's Hydra overrides (``.hydra/overrides.yaml``).
        budget_uav_steps, profile: the training budget (``train.total_uav_steps``; None for a
            reference policy, which does not train) and ``train.profile``, named on every figure.
        episodes: training rows of episodes.csv (empty frame when absent).
        eval: rows of eval.csv (empty frame when absent).
    """

    path: Path
    name: str
    method: str
    num_uavs: int
    num_tbs: int
    seed: int
    dt_s: float
    status: str
    reason: str = ""
    degraded: str = ""
    overrides: List[str] = field(default_factory=list)
    budget_uav_steps: Optional[int] = None  # train.total_uav_steps of a learned run (None: reference policy)
    profile: str = ""  # train.profile
    t_max_steps: Optional[int] = None  # T_max in control steps (the bound of survival), from the config
    episodes: pd.DataFrame = field(default_factory=pd.DataFrame, repr=False)
    eval: pd.DataFrame = field(default_factory=pd.DataFrame, repr=False)
    #: the resolved config, flattened (``{"radio.cross_tier_interference": True, ...}``)
    config: dict = field(default_factory=dict, repr=False)
    #: learning-curve bins of a results-set entry (:func:`hetnet_uav.analysis.results.learning_curve_bins`);
    #: empty for a run directory (its episodes.csv is read instead)
    bins: pd.DataFrame = field(default_factory=pd.DataFrame, repr=False)
    #: commit, command, dates of the run (results sets; ``provenance.json`` of a run directory)
    provenance: dict = field(default_factory=dict, repr=False)

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    @property
    def cross_tier(self) -> Optional[bool]:
        """``radio.cross_tier_interference`` of the run (None when its config does not say)."""
        value = self.config.get("radio.cross_tier_interference")
        return None if value is None else bool(value)

    @property
    def config_key(self) -> Tuple:
        """Every config value that can change what the run computes (:data:`RUN_NOISE_KEYS` left
        out), seed included: two runs with the same key are the same experiment."""
        return tuple(sorted((k, repr(v)) for k, v in self.config.items() if not is_noise_key(k)))

    @property
    def setting(self) -> Tuple[str, int, int]:
        """(method, M, B)."""
        return self.method, self.num_uavs, self.num_tbs

    def label(self) -> str:
        return f"{self.name} ({self.method}, M={self.num_uavs}, B={self.num_tbs}, seed={self.seed})"


@dataclass
class RunSet:
    """Everything found in the directories given to :func:`load_runs`.

    Attributes:
        runs: every hetnet-uav run directory found (any status), sorted by path.
        missing: ``"<multirun dir>: <overrides>"`` for each job a sweep expected that has
            no directory (never launched, or the sweep was stopped).
        skipped: one line per directory that was found but is not a hetnet-uav run.
        sources: the directories given.
    """

    runs: List[RunRecord]
    missing: List[str] = field(default_factory=list)
    skipped: List[str] = field(default_factory=list)
    sources: List[Path] = field(default_factory=list)

    @property
    def complete(self) -> List[RunRecord]:
        return [r for r in self.runs if r.complete]

    def problems(self) -> List[str]:
        """One line per failed / incomplete / missing job or skipped directory."""
        lines = [f"{r.status}: {r.label()}: {r.reason}" for r in self.runs if not r.complete]
        lines += [f"degraded: {r.label()}: {r.degraded}" for r in self.runs if r.complete and r.degraded]
        lines += [f"missing: {m}" for m in self.missing]
        lines += [f"skipped: {s}" for s in self.skipped]
        return lines


def load_runs(dirs: Sequence[os.PathLike | str] | os.PathLike | str) -> RunSet:
    """Read one or more run / multirun directories (or folders above them).

    Raises:
        AnalysisInputError: a directory does not exist, or holds no hetnet-uav run (it is
            empty, or a foreign directory); or no directory was given.
    """
    if isinstance(dirs, (str, os.PathLike)):
        dirs = [dirs]
    dirs = [Path(d).expanduser() for d in dirs]
    if not dirs:
        raise AnalysisInputError("no run or multirun directory given")
    runs: dict[Path, RunRecord] = {}
    missing: List[str] = []
    skipped: List[str] = []
    seen_multiruns: set = set()
    for d in dirs:
        if not d.exists():
            raise AnalysisInputError(f"{d}: no such directory")
        if not d.is_dir():
            raise AnalysisInputError(f"{d}: not a directory (give a run or multirun directory)")
        from .results import is_results_set, load_results

        if is_results_set(d):  # results/<set>/: entries, not run directories
            sub = load_results(d)
            for r in sub.runs:
                runs[r.path.resolve()] = r
            missing += sub.missing
            skipped += sub.skipped
            continue
        run_dirs, multirun_dirs = _find(d)
        found_here: List[RunRecord] = []
        foreign_here: List[str] = []
        for rd in run_dirs:
            key = rd.resolve()
            if key in runs:
                found_here.append(runs[key])
                continue
            try:
                record = _read_run(rd, base=d)
            except _Foreign as exc:
                foreign_here.append(f"{rd}: {exc}")
                continue
            runs[key] = record
            found_here.append(record)
        for md in multirun_dirs:
            if md.resolve() in seen_multiruns:
                continue
            seen_multiruns.add(md.resolve())
            missing += _missing_jobs(md, [r for r in found_here if _is_below(r.path, md)])
        if not found_here:
            if foreign_here:
                raise AnalysisInputError(f"{d}: not a hetnet-uav run or multirun directory ({foreign_here[0].split(': ', 1)[1]})")
            if multirun_dirs:
                raise AnalysisInputError(f"{d}: multirun directory without any job directory (no job has started)")
            raise AnalysisInputError(
                f"{d}: not a hetnet-uav run or multirun directory (no .hydra/config.yaml in it or below it)")
        skipped += foreign_here
    ordered = sorted(runs.values(), key=lambda r: str(r.path))
    _mark_duplicates(ordered)
    return RunSet(runs=ordered, missing=missing, skipped=skipped, sources=list(dirs))


def _mark_duplicates(runs: List[RunRecord]) -> None:
    """Of complete runs with the same method, M, B, seed and config (:attr:`RunRecord.config_key`:
    the radio regime included) keep the newest eval.csv, so that a setting swept twice (e.g.
    M = 20, B = 4 in fig3c and fig3d) does not count a seed twice; runs of another regime stay."""
    groups: dict = {}
    for r in runs:
        if r.complete:
            groups.setdefault((*r.setting, r.seed, r.config_key), []).append(r)
    for group in groups.values():
        if len(group) < 2:
            continue
        group.sort(key=lambda r: (r.path / "eval.csv").stat().st_mtime, reverse=True)
        for r in group[1:]:
            r.status = "duplicate"
            r.reason = f"same method, M, B, seed and config as {group[0].path}; left out"


# --------------------------------------------------------------------------- discovery
class _Foreign(Exception):
    """A Hydra run directory of some other application."""


def _find(root: Path) -> Tuple[List[Path], List[Path]]:
    """Run directories (with .hydra/config.yaml) and multirun directories below ``root``."""
    run_dirs: List[Path] = []
    multirun_dirs: List[Path] = []
    root_depth = len(root.resolve().parts)
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        if "multirun.yaml" in filenames:
            multirun_dirs.append(here)
        if (here / ".hydra" / "config.yaml").is_file():
            run_dirs.append(here)
            dirnames[:] = []  # a run directory holds no other runs
            continue
        depth = len(here.resolve().parts) - root_depth
        dirnames[:] = sorted(n for n in dirnames if n not in _SKIP_DIRS and not n.startswith(".")
                             and depth < MAX_SEARCH_DEPTH)
    return run_dirs, multirun_dirs


def _is_below(path: Path, parent: Path) -> bool:
    try:
        path.resolve().relative_to(parent.resolve())
        return True
    except ValueError:
        return False


# --------------------------------------------------------------------------- one run
def _read_run(run_dir: Path, base: Path) -> RunRecord:
    from omegaconf import OmegaConf

    try:
        cfg = OmegaConf.load(run_dir / ".hydra" / "config.yaml")
    except Exception as exc:  # noqa: BLE001 - any parse error: not ours
        raise _Foreign(f".hydra/config.yaml is unreadable ({type(exc).__name__})") from exc

    def get(key: str):
        value = OmegaConf.select(cfg, key, default=None, throw_on_missing=False)
        if value is None:
            raise _Foreign(f".hydra/config.yaml has no {key}: not a hetnet-uav run")
        return value

    try:
        method, num_uavs, num_tbs = str(get("method.name")), int(get("scenario.num_uavs")), int(get("scenario.num_tbs"))
        seed = int(get("seed"))
    except (TypeError, ValueError) as exc:
        raise _Foreign(f".hydra/config.yaml: {exc}") from exc
    if method == "scripted" and OmegaConf.select(cfg, "method.avoid_neighbours", default=True) is False:
        method = "scripted_naive"  # the naive controller is its own reference (learn.reference.reference_label)
    dt_s = OmegaConf.select(cfg, "physics.dt_s", default=None, throw_on_missing=False)
    reference = bool(OmegaConf.select(cfg, "method.reference", default=False))
    budget = OmegaConf.select(cfg, "train.total_uav_steps", default=None, throw_on_missing=False)
    t_max_s = OmegaConf.select(cfg, "scenario.t_max_s", default=None, throw_on_missing=False)
    profile = OmegaConf.select(cfg, "train.profile", default=None, throw_on_missing=False)
    overrides: List[str] = []
    ov_path = run_dir / ".hydra" / "overrides.yaml"
    if ov_path.is_file():
        try:
            overrides = [str(o) for o in OmegaConf.load(ov_path)]
        except Exception:  # noqa: BLE001 - overrides are informative only
            overrides = []
    name = run_dir.name if run_dir.resolve() == base.resolve() else str(run_dir.relative_to(base))
    record = RunRecord(path=run_dir, name=name, method=method, num_uavs=num_uavs, num_tbs=num_tbs, seed=seed,
                       dt_s=float(dt_s) if dt_s is not None else float("nan"), status="complete",
                       overrides=overrides,
                       budget_uav_steps=None if (reference or budget is None) else int(budget),
                       profile=str(profile) if profile is not None else "",
                       t_max_steps=(int(round(float(t_max_s) / float(dt_s)))
                                    if t_max_s is not None and dt_s is not None else None))
    record.config = _resolved_config(run_dir, cfg)
    # a resume that extended the budget rewrites run_config.yaml, not .hydra/config.yaml
    if record.budget_uav_steps is not None and record.config.get("train.total_uav_steps") is not None:
        record.budget_uav_steps = int(record.config["train.total_uav_steps"])
        record.profile = str(record.config.get("train.profile", record.profile))
    prov = run_dir / "provenance.json"
    if prov.is_file():
        try:
            record.provenance = dict(json.loads(prov.read_text()))
        except (OSError, ValueError):
            pass
    _read_tables(record)
    return record


def _resolved_config(run_dir: Path, cfg) -> dict:
    """The flattened resolved config: ``run_config.yaml`` (the runner writes it resolved), else
    ``.hydra/config.yaml`` resolved here (unresolvable interpolations kept as text)."""
    from omegaconf import OmegaConf

    path = run_dir / "run_config.yaml"
    try:
        if path.is_file():
            return flatten_config(OmegaConf.to_container(OmegaConf.load(path), resolve=False))
        return flatten_config(OmegaConf.to_container(cfg, resolve=True))
    except Exception:  # noqa: BLE001 - an interpolation we cannot resolve outside the app
        return flatten_config(OmegaConf.to_container(cfg, resolve=False))


def _job_status(run_dir: Path) -> Tuple[Optional[str], str]:
    """(status, error) from job_status.json, written by the CLI at the end of a job; for
    ``completed_degraded`` the error is the per-tier LLM failure counts."""
    path = run_dir / "job_status.json"
    if not path.is_file():
        return None, ""
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict):
            return None, ""
    except (OSError, ValueError):
        return None, ""
    status = str(data.get("status", "")) or None
    if status == "completed_degraded":
        fr = data.get("failure_fraction") or {}
        parts = [f"{tier} {rec.get('failures', 0)}/{rec.get('calls', 0)} LLM calls failed, {rec.get('skipped', 0)} "
                 f"skipped ({100 * float(fr.get(tier, 0.0)):.0f}% fell back)"
                 for tier, rec in sorted((data.get("llm") or {}).items()) if isinstance(rec, dict)]
        return status, "; ".join(parts) or "LLM calls failed"
    return status, str(data.get("error", "") or "")


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()


def _read_tables(record: RunRecord) -> None:
    """Fill ``episodes`` / ``eval`` and set ``status`` / ``reason``."""
    run_dir = record.path
    status, error = _job_status(run_dir)
    episodes_path, eval_path = run_dir / "episodes.csv", run_dir / "eval.csv"
    try:
        if episodes_path.is_file():
            record.episodes = _read_csv(episodes_path)
        if eval_path.is_file():
            record.eval = _read_csv(eval_path)
    except Exception as exc:  # noqa: BLE001 - a corrupt CSV fails this run, not the figures
        record.status, record.reason = "failed", f"unreadable CSV ({type(exc).__name__}: {str(exc).splitlines()[0]})"
        return
    n_train = len(record.episodes)
    if status == "failed":
        record.status = "failed"
        record.reason = f"job failed: {error or 'see the job log'} ({n_train} training episodes written)"
        return
    if status == "interrupted":
        record.status, record.reason = "incomplete", f"job interrupted ({n_train} training episodes; resume=true continues it)"
        return
    if not eval_path.is_file():
        record.status = "failed" if status in ("completed", "completed_degraded") else "incomplete"
        record.reason = (f"no eval.csv (job {status or 'still running or killed'}; "
                         f"{n_train} training episodes in episodes.csv)")
        return
    for label, table in (("eval.csv", record.eval), ("episodes.csv", record.episodes)):
        if label == "episodes.csv" and not episodes_path.is_file():
            continue
        if table.empty and label == "episodes.csv":
            continue
        absent = [c for c in REQUIRED_COLUMNS if c not in table.columns]
        if absent:
            record.status, record.reason = "failed", f"{label} lacks columns {', '.join(absent)}"
            return
    if record.eval.empty:
        if status in ("completed", "completed_degraded"):
            record.status, record.reason = "failed", "eval.csv has no rows (no evaluation flight ended within train.eval_duration_s)"
        else:  # the runner writes the header first: evaluation still running, or the job was killed
            record.status, record.reason = "incomplete", "eval.csv has no rows yet (evaluation still running or killed)"
        return
    if status == "completed_degraded":
        record.degraded = error
    if not record.episodes.empty:
        record.episodes = record.episodes.sort_values("episode", kind="stable").reset_index(drop=True)


# --------------------------------------------------------------------------- sweeps
def _missing_jobs(multirun_dir: Path, found: Iterable[RunRecord]) -> List[str]:
    """Jobs that ``multirun.yaml`` describes but that have no run directory."""
    from omegaconf import OmegaConf

    from .sweeps import expected_jobs

    try:
        cfg = OmegaConf.load(multirun_dir / "multirun.yaml")
        params = OmegaConf.select(cfg, "hydra.sweeper.params", default=None, throw_on_missing=False)
        params = OmegaConf.to_container(params) if params is not None else {}
        task = OmegaConf.select(cfg, "hydra.overrides.task", default=[], throw_on_missing=False)
        jobs = expected_jobs(params, [str(t) for t in task])
    except Exception:  # noqa: BLE001 - a sweep we cannot expand: report what exists only
        return []
    have = {frozenset(r.overrides) for r in found}
    return [f"{multirun_dir}: {' '.join(job)}" for job in jobs if frozenset(job) not in have]
