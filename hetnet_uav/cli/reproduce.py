"""``uav-hier reproduce <profile>``: the paper's Fig. 3a-d from one command, resumable.

The driver plans every job of the paper's grids (:data:`GRIDS`) for the five learned methods and
the four references, skips the jobs whose results entry is complete, resumes or restarts the
others as ordinary ``uav-hier train`` run directories under ``<out>/runs/<key>/``, exports each
finished run into the compact results set ``<results>/runs/<key>/``
(:func:`hetnet_uav.analysis.results.export_run`), and draws every figure and summary from the
results set alone (``uav-hier figures <results>``).

Run directories go to ``outputs/reproduce/<profile>/runs/`` (``--out``; not committed), the results
set to ``results/<profile>/`` (``--results``), the figures to ``results/<profile>/figures/``.

- Fig. 3a/3b: M = 20, B = 4. Fig. 3c: B = 0 … 8 at M = 20, in the paper's regime (tiers on one
  carrier, ``radio.cross_tier_interference=true``) and with separate carriers (the radio
  default). Fig. 3d: M = 5 … 30 at B = 4. The M = 20, B = 4 separate-carrier setting is shared
  by Fig. 3a, 3b, 3d and the separate-carrier Fig. 3c: one job per seed and method.
- A job's key names every setting that differs between the grids (method, M, B, radio regime,
  seed); its overrides are stored with the entry, and an entry made with other overrides (e.g. a
  smaller budget) is not counted as finished: its run is resumed with the new budget (the runner
  allows a resume to extend the budget) or restarted.
- Launchers: ``local`` (joblib threads, each job a subprocess), ``ray`` / ``slurm`` (each job a
  one-job ``uav-hier train -m hydra/launcher=ray_cluster|slurm`` through the Hydra launchers of
  ``conf/hydra/launcher/``, ``--n-jobs`` of them at a time).

Usage and costs: docs/reproduce.md.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

LEARNED_METHODS = ("ddqn", "hier_llm", "edge_only", "haps_only", "envelope")
REFERENCE_METHODS = ("scripted", "scripted_naive", "random", "hover_best_node")
ALL_METHODS = LEARNED_METHODS + REFERENCE_METHODS
#: ``--launcher`` -> Hydra launcher config of the one-job multiruns (``local``: the driver's own joblib
#: threads; ``hydra-local``: the Ray / SLURM code path on this machine, to try a cluster setup)
LAUNCHERS = {"local": None, "ray": "ray_cluster", "slurm": "slurm", "hydra-local": "local"}
#: Fig. 3c's regime in the paper (docs/modeling/radio.md); the radio default is the other one.
PAPER_FIG3C_CROSS_TIER = True


@dataclass(frozen=True)
class Profile:
    """A reproduction's budget and grid.

    Attributes:
        train: the ``conf/train`` profile of every job (``smoke``, ``quick``, ``paper``).
        seeds: training seeds.
        tbs_values: B of Fig. 3c (at M = 20); uav_values: M of Fig. 3d (at B = 4).
        extra: overrides of every job.
    """

    name: str
    train: str
    seeds: Tuple[int, ...]
    tbs_values: Tuple[int, ...]
    uav_values: Tuple[int, ...]
    extra: Tuple[str, ...] = ()


PROFILES = {
    # seconds per job: tests and CI (train=smoke: 2,000 UAV transitions, a 5 s evaluation; 2 s
    # flights so that training flights end and every figure has a curve)
    "smoke": Profile("smoke", "smoke", (0,), (0, 4), (5, 20), ("scenario.t_max_s=2.0",)),
    "quick": Profile("quick", "quick", (0, 1, 2), tuple(range(9)), (5, 10, 15, 20, 25, 30)),
    "paper": Profile("paper", "paper", (0, 1, 2), tuple(range(9)), (5, 10, 15, 20, 25, 30)),
}


@dataclass(frozen=True)
class Job:
    method: str
    num_uavs: int
    num_tbs: int
    cross_tier: bool
    seed: int
    overrides: Tuple[str, ...]

    @property
    def key(self) -> str:
        """Every setting that differs between the grids: method, M, B, radio regime, seed."""
        regime = "xtier" if self.cross_tier else "sepcar"
        return f"{self.method}_M{self.num_uavs}_B{self.num_tbs}_{regime}_s{self.seed}"

    @property
    def learned(self) -> bool:
        return self.method in LEARNED_METHODS


def grids(profile: Profile) -> Dict[str, List[Tuple[int, int, bool]]]:
    """Figure -> its (M, B, cross_tier) settings."""
    sep = not PAPER_FIG3C_CROSS_TIER
    return {
        "fig3a": [(20, 4, False)],
        "fig3b": [(20, 4, False)],
        "fig3c": [(20, b, PAPER_FIG3C_CROSS_TIER) for b in profile.tbs_values],
        "fig3c_separate_carriers": [(20, b, sep) for b in profile.tbs_values],
        "fig3d": [(m, 4, False) for m in profile.uav_values],
    }


class ReproduceError(ValueError):
    """A bad argument of ``uav-hier reproduce`` (one line)."""


def plan(
    profile: Profile,
    methods: Sequence[str] = ALL_METHODS,
    only: Optional[Sequence[str]] = None,
    method_train: Optional[Dict[str, str]] = None,
    extra: Sequence[str] = (),
    method_extra: Optional[Dict[str, List[str]]] = None,
) -> Tuple[List[Job], Dict[str, List[str]]]:
    """The jobs of ``profile`` (each setting once, whatever figures share it) and figure -> keys.

    Args:
        methods: methods to run (learned and references).
        only: figures to include (default: all of :func:`grids`).
        method_train: method -> ``conf/train`` profile overriding the profile's (per-method budget).
        extra: overrides of every job; method_extra: method -> overrides of its jobs.
    """
    all_grids = grids(profile)
    only = list(only) if only else list(all_grids)
    bad = [f for f in only if f not in all_grids]
    if bad:
        raise ReproduceError(f"--only {','.join(bad)}: unknown figure; allowed: {', '.join(all_grids)}")
    bad = [m for m in methods if m not in ALL_METHODS]
    if bad:
        raise ReproduceError(f"--methods {','.join(bad)}: unknown method; allowed: {', '.join(ALL_METHODS)}")
    method_train = dict(method_train or {})
    method_extra = dict(method_extra or {})
    jobs: Dict[str, Job] = {}
    figure_keys: Dict[str, List[str]] = {}
    for fig in only:
        keys = []
        for m, b, xt in all_grids[fig]:
            for method in methods:
                for seed in profile.seeds:
                    ov = (
                        f"method={method}",
                        f"scenario.num_uavs={m}",
                        f"scenario.num_tbs={b}",
                        f"radio.cross_tier_interference={str(xt).lower()}",
                        f"seed={seed}",
                        f"train={method_train.get(method, profile.train)}",
                        "train.progress=log",
                        "train.tensorboard=false",
                        *profile.extra,
                        *extra,
                        *method_extra.get(method, []),
                    )
                    job = Job(method, m, b, xt, seed, ov)
                    jobs.setdefault(job.key, job)
                    keys.append(job.key)
        figure_keys[fig] = keys
    # longest first (learned, large M), so that the last job to finish is a short one
    ordered = sorted(jobs.values(), key=lambda j: (not j.learned, j.method != "hier_llm", -j.num_uavs, j.key))
    return ordered, figure_keys


# --------------------------------------------------------------------------- provenance
def git_commit(repo: Optional[Path] = None) -> str:
    """HEAD of the code's repository, ``+dirty`` when tracked files differ; ``unknown`` outside git."""
    repo = repo or Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=30,
        ).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


# --------------------------------------------------------------------------- one job
def _interrupt(procs: Sequence[subprocess.Popen], grace_s: float = 60.0) -> None:
    """SIGTERM to each running job (the runner handles it as Ctrl-C: it checkpoints and writes
    job_status.json), then SIGKILL to those still running after ``grace_s``: no job outlives the
    driver. Not SIGINT: a driver started in the background by a shell (``cmd &``) passes on an
    ignored SIGINT to its jobs, which then trained on until killed."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    for p in procs:
        try:
            p.wait(timeout=max(0.1, grace_s - (time.monotonic() - t0)))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@dataclass
class Outcome:
    key: str
    action: str  # skipped | exported | fresh | resumed | failed
    wall_s: float = 0.0
    detail: str = ""


@dataclass
class Driver:
    """Runs the planned jobs and keeps the results set (see the module docstring)."""

    work_dir: Path
    results_dir: Path
    launcher: str = "local"
    n_jobs: int = 1
    set_command: str = ""
    commit: str = ""
    python: Sequence[str] = field(default_factory=lambda: [sys.executable, "-m", "hetnet_uav"])
    _procs: Dict[str, subprocess.Popen] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _stopping: bool = False

    def run_dir(self, job: Job) -> Path:
        return self.work_dir / "runs" / job.key

    def entry_dir(self, job: Job) -> Path:
        return self.results_dir / "runs" / job.key

    def finished(self, job: Job) -> bool:
        """Its results entry is complete and was made with this job's overrides."""
        from hetnet_uav.analysis.results import read_entry_meta

        meta = read_entry_meta(self.entry_dir(job))
        return meta is not None and list(meta.get("provenance", {}).get("overrides", [])) == list(
            job.overrides
        )

    # ------------------------------------------------------------------ launching
    def _train_argv(self, job: Job, resume: bool, overwrite: bool) -> List[str]:
        rd = self.run_dir(job)
        if self.launcher == "local":
            if resume:
                return ["train", "resume=true", f"run_dir={rd}", *job.overrides]
            return [
                "train",
                *job.overrides,
                f"hydra.run.dir={rd}",
                *(["overwrite=true"] if overwrite else []),
            ]
        # one-job multirun through the Hydra launcher (Ray / SLURM); cwd of the job = its run dir
        return [
            "train",
            "-m",
            f"hydra/launcher={LAUNCHERS[self.launcher]}",
            f"hydra.sweep.dir={rd.parent}",
            f"hydra.sweep.subdir={rd.name}",
            *job.overrides,
            *(["resume=true"] if resume else (["overwrite=true"] if overwrite else [])),
        ]

    def _call(self, job: Job, argv: List[str], log_path: Path) -> int:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, "a") as log:
            log.write(f"\n# {_now()} uav-hier {shlex.join(argv)}\n")
            log.flush()
            with self._lock:
                if self._stopping:
                    return 130
                proc = subprocess.Popen(
                    [*self.python, *argv], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
                )
                self._procs[job.key] = proc
            try:
                return proc.wait()
            except BaseException:  # Ctrl-C / SIGTERM while this thread waits (always so with --n-jobs 1)
                _interrupt([proc])
                raise
            finally:
                with self._lock:
                    self._procs.pop(job.key, None)

    def stop(self, grace_s: float = 60.0) -> None:
        """Interrupt the running jobs (SIGTERM: each runner checkpoints and writes its status)."""
        with self._lock:
            self._stopping = True
            procs = list(self._procs.values())
        _interrupt(procs, grace_s)

    def run_job(self, job: Job) -> Outcome:
        """Skip, export, resume or (re)start one job, then export it."""
        from hetnet_uav.analysis.loading import _read_run
        from hetnet_uav.analysis.results import export_run

        if self.finished(job):
            return Outcome(job.key, "skipped")
        rd = self.run_dir(job)
        prov_path = rd / "provenance.json"
        prov = {}
        if prov_path.is_file():
            try:
                prov = json.loads(prov_path.read_text())
            except ValueError:
                prov = {}
        same = list(prov.get("overrides", [])) == list(job.overrides)
        if same and (rd / "eval.csv").is_file():
            try:
                if _read_run(rd, base=rd).complete:
                    export_run(rd, self.entry_dir(job), key=job.key)
                    return Outcome(job.key, "exported")
            except Exception:  # noqa: BLE001 - a damaged run directory: run it again
                pass
        # not finished: resume a learned run from its checkpoint, else start afresh
        resume = job.learned and (rd / "checkpoint.json").is_file()
        for name in ("eval.csv", "eval_trajectory.npz", "job_status.json"):  # an unfinished run's stale end
            if (rd / name).exists():
                (rd / name).unlink()
        rd.mkdir(parents=True, exist_ok=True)
        log_path = self.work_dir / "logs" / f"{job.key}.log"
        t0 = time.perf_counter()
        action = "resumed" if resume else "fresh"
        overwrite = any((rd / n).exists() for n in ("checkpoint.json", "episodes.csv", "model.zip"))
        argv = self._train_argv(job, resume=resume, overwrite=overwrite)
        self._write_prov(prov_path, job, argv, started=_now(), previous=prov)
        code = self._call(job, argv, log_path)
        if code == 2 and resume and not self._stopping:  # resume refused (config changed): start afresh
            action = "fresh"
            argv = self._train_argv(job, resume=False, overwrite=True)
            self._write_prov(prov_path, job, argv, started=_now(), previous=prov)
            code = self._call(job, argv, log_path)
        wall = time.perf_counter() - t0
        data = json.loads(prov_path.read_text())
        # the job's wall time summed over its sittings (an interrupted one counts towards its resume)
        data["wall_time_s"] = round(wall + float(data.get("wall_time_s_before", 0.0)), 1)
        if code == 0:
            data["finished"] = _now()
        prov_path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
        if code != 0:
            return Outcome(job.key, "failed", wall, f"exit code {code}; log: {log_path}")
        try:
            export_run(rd, self.entry_dir(job), key=job.key)
        except Exception as exc:  # noqa: BLE001 - reported, the next run of the command retries it
            return Outcome(job.key, "failed", wall, f"export: {exc}")
        return Outcome(job.key, action, wall)

    def _write_prov(self, path: Path, job: Job, argv: List[str], started: str, previous: dict) -> None:
        # a resume continues the run: its earlier sittings' wall time counts; a fresh start does not
        before = float(previous.get("wall_time_s", 0.0) or 0.0) if "resume=true" in argv else 0.0
        data = {
            "commit": self.commit,
            "command": "uav-hier " + shlex.join(argv),
            "set_command": self.set_command,
            "overrides": list(job.overrides),
            "key": job.key,
            "started": started,
            "launcher": self.launcher,
            "wall_time_s_before": before,
            "host": os.uname().nodename,
        }
        path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")

    def run(self, jobs: Sequence[Job], log=print) -> List[Outcome]:
        """Every job (``n_jobs`` at a time); Ctrl-C / SIGTERM interrupts the running ones cleanly."""
        from joblib import Parallel, delayed

        todo = [j for j in jobs if not self.finished(j)]
        done = len(jobs) - len(todo)
        log(
            f"uav-hier reproduce: {len(jobs)} jobs, {done} finished (skipped), {len(todo)} to run "
            f"on {self.launcher} ({self.n_jobs} at a time)"
        )
        counter = {"n": 0}

        def one(job: Job) -> Outcome:
            if self._stopping:
                return Outcome(job.key, "failed", 0.0, "interrupted before it started")
            out = self.run_job(job)
            with self._lock:
                counter["n"] += 1
                detail = f" {out.detail}" if out.detail else ""
                log(f"[{counter['n']}/{len(todo)}] {job.key}: {out.action} ({out.wall_s:.0f} s){detail}")
            return out

        outcomes = [Outcome(j.key, "skipped") for j in jobs if j not in todo]
        if todo:
            outcomes += Parallel(n_jobs=max(1, self.n_jobs), backend="threading")(
                delayed(one)(j) for j in todo
            )
        return outcomes


# --------------------------------------------------------------------------- entry point
def plan_lines(driver: Driver, jobs: Sequence[Job], figure_keys: Dict[str, List[str]]) -> List[str]:
    """The plan in words: per figure its jobs (learned / reference) and how many are finished."""
    by_key = {j.key: j for j in jobs}
    done = {j.key for j in jobs if driver.finished(j)}
    lines = [
        f"{len(jobs)} jobs ({sum(j.learned for j in jobs)} learned, {sum(not j.learned for j in jobs)} "
        f"reference), {len(done)} finished, {len(jobs) - len(done)} to run; results set {driver.results_dir}"
    ]
    for fig, keys in figure_keys.items():
        learned = sum(by_key[k].learned for k in keys)
        lines.append(
            f"  {fig}: {len(keys)} jobs ({learned} learned), {sum(k in done for k in keys)} finished"
        )
    return lines


def _parse_method_map(items: Sequence[str], what: str) -> Dict[str, List[str]]:
    out: Dict[str, List[str]] = {}
    for item in items:
        method, sep, value = item.partition(":" if what == "--set" else "=")
        if not sep or method not in ALL_METHODS or not value:
            raise ReproduceError(
                f"{what} {item!r}: expected METHOD{':KEY=VALUE' if what == '--set' else '=PROFILE'} "
                f"with METHOD one of {', '.join(ALL_METHODS)}"
            )
        out.setdefault(method, []).append(value)
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uav-hier reproduce",
        description="the paper's Fig. 3a-d from one command "
        "(resumable: re-run it to continue; docs/reproduce.md)",
    )
    p.add_argument("profile", help=f"budget and grid: {', '.join(PROFILES)}")
    p.add_argument(
        "--out",
        default=None,
        help="work directory of the run directories (default outputs/reproduce/<profile>)",
    )
    p.add_argument("--results", default=None, help="the results set (default results/<profile>)")
    p.add_argument("--launcher", default="local", help="local (joblib), ray or slurm (Hydra launchers)")
    p.add_argument("--n-jobs", type=int, default=None, help="jobs at a time (default: cores; ray/slurm: 64)")
    p.add_argument(
        "--only", default=None, help="figures, comma-separated: " + ", ".join(grids(PROFILES["smoke"]))
    )
    p.add_argument("--methods", default=None, help="methods, comma-separated (default: all nine)")
    p.add_argument("--seeds", default=None, help="seeds, comma-separated (default: the profile's)")
    p.add_argument("--tbs", default=None, help="B values of Fig. 3c, comma-separated")
    p.add_argument("--uavs", default=None, help="M values of Fig. 3d, comma-separated")
    p.add_argument(
        "--budget",
        action="append",
        default=[],
        metavar="METHOD=PROFILE",
        help="a method's train profile, e.g. envelope=paper (repeatable)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="[METHOD:]KEY=VALUE",
        help="an override of every job, or of one method's jobs (repeatable)",
    )
    p.add_argument("--no-figures", action="store_true", help="run and export only")
    p.add_argument(
        "--dry-run", action="store_true", help="print the plan (jobs per figure, finished, to run) and stop"
    )
    p.add_argument("--figures-out", default=None, help="where to draw (default <results>/figures)")
    return p


def _ints(text: Optional[str], name: str) -> Optional[Tuple[int, ...]]:
    if text is None:
        return None
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ReproduceError(f"{name} {text!r}: expected comma-separated integers") from None
    if not values or min(values) < 0:
        raise ReproduceError(f"{name} {text!r}: expected comma-separated integers >= 0")
    return values


def main(argv: Optional[Sequence[str]] = None, log=print) -> int:
    """``uav-hier reproduce``: 0 when every job finished and the figures were drawn, 1 when some
    job failed (the figures are drawn from the others), 2 on a bad argument, 130 interrupted."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        if args.profile not in PROFILES:
            raise ReproduceError(f"profile {args.profile!r}: allowed: {', '.join(PROFILES)}")
        if args.launcher not in LAUNCHERS:
            raise ReproduceError(f"--launcher {args.launcher!r}: allowed: {', '.join(LAUNCHERS)}")
        if args.n_jobs is not None and args.n_jobs < 1:
            raise ReproduceError(f"--n-jobs {args.n_jobs}: must be >= 1")
        base = PROFILES[args.profile]
        profile = Profile(
            base.name,
            base.train,
            _ints(args.seeds, "--seeds") or base.seeds,
            _ints(args.tbs, "--tbs") or base.tbs_values,
            _ints(args.uavs, "--uavs") or base.uav_values,
            base.extra,
        )
        methods = [m for m in (args.methods or ",".join(ALL_METHODS)).split(",") if m]
        method_train = {k: v[-1] for k, v in _parse_method_map(args.budget, "--budget").items()}
        bad = [v for v in method_train.values() if v not in PROFILES]
        if bad:
            raise ReproduceError(f"--budget ...={bad[0]}: allowed train profiles: {', '.join(PROFILES)}")
        every = [s for s in args.set if ":" not in s.split("=", 1)[0]]
        if any("=" not in s for s in every):
            raise ReproduceError(f"--set {[s for s in every if '=' not in s][0]!r}: expected KEY=VALUE")
        per_method = _parse_method_map([s for s in args.set if s not in every], "--set")
        only = [f for f in args.only.split(",") if f] if args.only else None
        jobs, figure_keys = plan(profile, methods, only, method_train, every, per_method)
    except ReproduceError as exc:
        print(f"uav-hier reproduce: {exc}", file=sys.stderr)
        return 2
    work = Path(args.out or f"outputs/reproduce/{profile.name}").expanduser().absolute()
    results = Path(args.results or f"results/{profile.name}").expanduser().absolute()
    n_jobs = args.n_jobs or (os.cpu_count() or 1 if args.launcher == "local" else 64)
    command = "uav-hier reproduce " + shlex.join(list(sys.argv[1:] if argv is None else argv))
    driver = Driver(work, results, args.launcher, n_jobs, set_command=command, commit=git_commit())
    if args.dry_run:
        for line in plan_lines(driver, jobs, figure_keys):
            log(line)
        return 0
    from hetnet_uav.analysis.results import SET_FILE, read_set, write_set

    info = read_set(results) if (results / SET_FILE).is_file() else {}
    sessions = list(info.get("sessions", []))
    info.update(
        {
            "name": results.name,
            "profile": profile.name,
            "command": command,
            "jobs": [j.key for j in jobs],
            "grids": figure_keys,
            "commit": driver.commit,
            "seeds": list(profile.seeds),
            "methods": methods,
        }
    )
    write_set(results, info)

    def on_signal(signum, frame):  # SIGTERM: stop like Ctrl-C
        raise KeyboardInterrupt

    previous = (
        signal.signal(signal.SIGTERM, on_signal)
        if threading.current_thread() is threading.main_thread()
        else None
    )
    t0 = time.perf_counter()
    started = _now()
    try:
        outcomes = driver.run(jobs, log=log)
    except KeyboardInterrupt:
        log(
            "uav-hier reproduce: interrupted; stopping the running jobs (re-run the same command to continue)"
        )
        driver.stop()
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    counts: Dict[str, int] = {}
    for o in outcomes:
        counts[o.action] = counts.get(o.action, 0) + 1
    wall = time.perf_counter() - t0
    per_fig = {
        fig: round(sum(o.wall_s for o in outcomes if o.key in set(keys)), 1)
        for fig, keys in figure_keys.items()
    }
    sessions.append(
        {
            "started": started,
            "wall_s": round(wall, 1),
            "launcher": args.launcher,
            "n_jobs": n_jobs,
            "counts": counts,
            "job_wall_s_by_figure": per_fig,
            "commit": driver.commit,
        }
    )
    info["sessions"] = sessions
    write_set(results, info)
    failed = [o for o in outcomes if o.action == "failed"]
    for o in failed:
        log(f"failed: {o.key}: {o.detail}")
    log(f"uav-hier reproduce: {counts} in {wall:.0f} s; job time by figure [s]: {per_fig}")
    if not args.no_figures:
        from hetnet_uav.analysis.figures import make_figures

        try:
            written = make_figures(results, args.figures_out)
        except Exception as exc:  # noqa: BLE001 - one line, like uav-hier figures
            print(f"uav-hier reproduce: figures: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        log(f"uav-hier reproduce: drew {len(written)} files in {Path(next(iter(written.values()))).parent}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
