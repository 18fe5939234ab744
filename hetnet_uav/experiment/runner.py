"""The runner: one resolved config -> env -> (cognition) -> learner -> callbacks -> train -> eval.

``run_experiment(cfg, run_dir)`` is what ``uav-hier train`` calls in its Hydra run
directory; ``evaluate_run(cfg, run_dir)`` what ``uav-hier eval run_dir=...`` calls.
Outputs and their columns: ``docs/outputs.md``.
"""

from __future__ import annotations

import csv
import os
import shutil
import tempfile
import time
import zipfile
from pathlib import Path

from omegaconf import OmegaConf

from hetnet_uav.learn.evaluate import TrajectoryRecorder, greedy_act, motion_dither_act, rollout
from hetnet_uav.learn.factory import load_learner, make_learner, set_torch_threads

from .callbacks import CheckpointCallback, EpisodeCsvCallback, ProgressCallback, RunClock, StepsCsvCallback
from .checkpoint import (STORAGE_ERRNOS, Checkpointer, CheckpointState, ResumeRefused, RunDirTaken, RunError,
                         RunLock, StorageError, sh, sha256_file, write_atomic)
from .progress import CountingEnv, ProgressReporter, RunningStats
from .recorder import EPISODE_COLUMNS, CsvTable, EpisodeRecorder, steps_columns

RUN_CONFIG = "run_config.yaml"


# ----------------------------------------------------------------------------- building blocks
def check_run_dir(run_dir: str | os.PathLike) -> Path:
    """Create ``run_dir`` if needed and prove it is writable; else one-line :class:`RunError`."""
    path = Path(run_dir)
    try:
        path.mkdir(parents=True, exist_ok=True)
        # a unique probe: two jobs racing for one directory must not delete each other's
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write_test."):
            pass
    except OSError as exc:
        raise RunError(f"output directory {path} is not writable: {exc.strerror or exc}") from exc
    return path


def build_env(cfg, run_dir: str | os.PathLike | None = None):
    """The ``SwarmEnv`` of ``cfg``, wrapped by the cognition layer if the method has an LLM tier."""
    from hetnet_uav.env.core import SwarmEnv

    env = SwarmEnv(cfg)
    if cfg.method.edge_llm or cfg.method.haps_llm:
        try:
            from hetnet_uav.cognition import wrap_env
        except ImportError as exc:
            raise RunError(f"method {cfg.method.name} needs hetnet_uav.cognition.wrap_env, which is not "
                           f"available ({exc})") from exc
        env = wrap_env(env, cfg, str(run_dir) if run_dir is not None else None)
    return env


def build_vec_env(env):
    from hetnet_uav.env.vec import SwarmVecEnv

    return SwarmVecEnv(env)


def run_meta(cfg, run_dir: str | os.PathLike, phase: str, seed: int | None = None) -> dict:
    """The constant columns of episodes.csv / eval.csv."""
    return {"run_id": Path(run_dir).resolve().name, "method": str(cfg.method.name),
            "seed": int(cfg.seed if seed is None else seed), "num_uavs": int(cfg.scenario.num_uavs),
            "num_tbs": int(cfg.scenario.num_tbs), "phase": phase}


def _resume_seed(cfg, resumes: int) -> int:
    """Env seed of the n-th (re)start: the run seed first, a derived one after each resume."""
    return int(cfg.seed) if resumes == 0 else int(cfg.seed) * 1_000_003 + 7919 * resumes


# ----------------------------------------------------------------------------- run directory
#: Files and folders of a run that a fresh training run would overwrite (``overwrite=true`` removes them).
RUN_OUTPUTS = ("checkpoint.json", "model.zip", "checkpoints", "episodes.csv", "steps.csv", "eval.csv",
               "eval.csv.partial", "eval_trajectory.npz", "llm_transcript.jsonl", RUN_CONFIG, "tb",
               "job_status.json")

#: Keys a resume may change (all others must equal the run's saved config): a larger budget
#: and the output, logging, evaluation and LLM-connection knobs (``docs/outputs.md``).
RESUME_ALLOWED = (
    "train.total_uav_steps", "train.profile", "train.progress", "train.log_every_s", "train.tensorboard",
    "train.torch_threads", "train.device", "train.eval_seeds", "train.eval_duration_s", "train.eval_trajectory",
    "train.eval_motion_epsilon",
    "train.checkpoint_every_uav_steps", "train.save_replay_buffer", "cognition.write_transcript",
    "cognition.transcript_segment_mb",
    "cognition.wait_margin_s", "cognition.breaker_failures", "cognition.breaker_wait_budget_s",
    "cognition.breaker_retry_ticks", "cognition.breaker_max_retry_ticks", "cognition.max_failure_fraction",
    "resume", "run_dir", "overwrite",
    *(f"llm.{t}.{k}" for t in ("edge", "haps")
      for k in ("base_url", "api_key_env", "timeout_s", "max_retries", "retry_backoff_s", "max_concurrency")),
)


def _flat(node, prefix: str = ""):
    for k, v in node.items():
        if isinstance(v, dict) and v:
            yield from _flat(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def saved_run_config(path: Path):
    """The run's own resolved config (run_config.yaml, else .hydra/config.yaml), or None."""
    for candidate in (path / RUN_CONFIG, path / ".hydra" / "config.yaml"):
        if candidate.is_file():
            try:
                return OmegaConf.load(candidate)
            except Exception as exc:  # noqa: BLE001 - a damaged config file
                raise RunError(f"cannot read {candidate}: {type(exc).__name__}: {str(exc).splitlines()[0]}") from exc
    return None


def resume_config_changes(saved, cfg) -> list[str]:
    """``key (saved -> new)`` for every key a resume may not change (:data:`RESUME_ALLOWED`);
    keys the saved config lacks (added to the schema since) are not compared."""
    old = dict(_flat(OmegaConf.to_container(saved, resolve=True)))
    new = dict(_flat(OmegaConf.to_container(cfg, resolve=True)))
    out = []
    for key in sorted(old, key=lambda k: (not k.startswith("method."), k)):  # a changed method explains the rest
        if key in RESUME_ALLOWED or key.startswith("hydra."):
            continue
        if key in new and new[key] != old[key]:
            out.append(f"{key} ({old[key]!r} -> {new[key]!r})")
        elif key not in new:
            out.append(f"{key} ({old[key]!r} -> absent)")
    if "train.total_uav_steps" in old and int(new.get("train.total_uav_steps", 0)) < int(old["train.total_uav_steps"]):
        out.append(f"train.total_uav_steps ({old['train.total_uav_steps']} -> {new.get('train.total_uav_steps')}: "
                   "a resume can only extend the budget)")
    return out


def check_resume_config(cfg, path: Path) -> None:
    """Refuse a resume whose config differs from the run's in anything but :data:`RESUME_ALLOWED`."""
    saved = saved_run_config(path)
    if saved is None:
        return
    changes = resume_config_changes(saved, cfg)
    if changes:
        shown = ", ".join(changes[:6]) + (f" and {len(changes) - 6} more" if len(changes) > 6 else "")
        raise ResumeRefused(f"resume=true cannot change the run's config: {shown}; a resume may only raise "
                       "train.total_uav_steps or change output/logging/evaluation knobs — start a new run for "
                       "another setting")


def prepare_run_dir(path: Path, overwrite: bool) -> None:
    """A fresh training run: refuse a directory that holds a run unless ``overwrite``, which clears it."""
    taken = (path / "checkpoint.json").exists() or (path / "episodes.csv").exists() or (path / "model.zip").exists()
    if not taken:
        return
    if not overwrite:
        what = "a finished run" if (path / "eval.csv").is_file() else "a run"
        raise RunDirTaken(f"{path} already holds {what}; continue it with: uav-hier train resume=true "
                          f"run_dir={sh(path)}, or replace it with overwrite=true")
    from hetnet_uav.cognition.transcript import segment_files

    for _, p in segment_files(path / "llm_transcript.jsonl"):  # the transcript's rotated segments
        p.unlink()
    for p in path.glob("eval_*"):  # the old model's evaluations in other settings (uav-hier eval overrides)
        if p.is_file() and p.name != "eval_trajectory.npz":
            p.unlink()
    for name in RUN_OUTPUTS:
        p = path / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()


def _merge_llm(base: dict, current: dict) -> dict:
    """Per-tier LLM counters ``base + current`` (numbers added, the latest state kept)."""
    out = {t: dict(v) for t, v in (base or {}).items()}
    for tier, rec in (current or {}).items():
        dst = out.setdefault(tier, {})
        for k, v in rec.items():
            dst[k] = dst.get(k, 0) + v if isinstance(v, (int, float)) and not isinstance(v, bool) else v
    return out


def llm_health(llm: dict, max_failure_fraction: float) -> dict:
    """Failure fraction of each tier = (failed + skipped calls) / (calls + skipped); the run's status:
    ``completed_degraded`` when any call failed or was skipped, ``exceeded`` when a fraction
    passes ``max_failure_fraction``."""
    fractions = {}
    for tier, rec in (llm or {}).items():
        decisions = int(rec.get("calls", 0)) + int(rec.get("skipped", 0))
        failed = int(rec.get("failures", 0)) + int(rec.get("skipped", 0))
        fractions[tier] = failed / decisions if decisions else 0.0
    degraded = any(int(r.get("failures", 0)) + int(r.get("skipped", 0)) > 0 for r in (llm or {}).values())
    return {"status": "completed_degraded" if degraded else "completed", "failure_fraction": fractions,
            "max_failure_fraction": float(max_failure_fraction),
            "exceeded": any(f > float(max_failure_fraction) for f in fractions.values())}


def llm_summary_line(llm: dict, health: dict) -> str:
    """``edge 120/120 calls failed (100%), 40 skipped, degraded 1x; haps ...`` (empty without LLM tiers)."""
    parts = []
    for tier, rec in sorted((llm or {}).items()):
        frac = health["failure_fraction"].get(tier, 0.0)
        parts.append(f"{tier} {rec.get('failures', 0)}/{rec.get('calls', 0)} calls failed, {rec.get('skipped', 0)} "
                     f"skipped ({100 * frac:.1f}% of decisions fell back), degraded {rec.get('degraded', 0)}x")
    return "; ".join(parts)


# ----------------------------------------------------------------------------- training
def run_experiment(cfg, run_dir: str | os.PathLike) -> dict:
    """Train ``cfg.method`` for ``train.total_uav_steps`` UAV transitions, then evaluate.

    Writes episodes.csv, steps.csv, model.zip, checkpoint.json, checkpoints/, tb/, eval.csv
    and eval_trajectory.npz into ``run_dir`` (docs/outputs.md). With ``cfg.resume`` it
    continues from the last checkpoint there (the config may only raise the budget or change
    output knobs). A KeyboardInterrupt saves a checkpoint and is re-raised (the run stays
    resumable). The run directory is locked for the job's lifetime; a directory that holds a
    run is refused unless ``resume`` or ``overwrite``.

    :return: summary dict ``{"uav_steps", "episodes", "eval_episodes", "wall_time_s", "run_dir",
        "llm", "status", "failure_fraction", "max_failure_fraction", "exceeded"}``.
    :raises RunError: unwritable or busy ``run_dir``, a run there without ``resume``/``overwrite``,
        ``resume=true`` without a valid checkpoint or with a changed config, damaged CSVs; a
        :class:`~.checkpoint.StorageError` when the disk fills up or turns read-only.
    """
    t0 = time.perf_counter()
    path = check_run_dir(run_dir)
    lock = RunLock(path).acquire()
    try:
        if bool(cfg.method.get("reference", False)):  # random / hover_best_node / scripted: nothing to train
            from .reference import run_reference

            if not bool(cfg.get("resume", False)):
                prepare_run_dir(path, bool(cfg.get("overwrite", False)))
            return run_reference(cfg, path, build_env, run_meta, RUN_CONFIG)
        return _train(cfg, path, t0)
    except OSError as exc:
        if exc.errno in STORAGE_ERRNOS:
            last = Checkpointer(path).state_hint()
            raise StorageError(f"writing {exc.filename or path} failed: {exc.strerror or exc}; {last}") from exc
        raise
    finally:
        lock.release()


def _train(cfg, path: Path, t0: float) -> dict:
    tc = cfg.train
    set_torch_threads(cfg)
    checkpointer = Checkpointer(path, keep_history=True, save_replay_buffer=bool(tc.get("save_replay_buffer", False)))
    resume = bool(cfg.get("resume", False))
    if resume:
        try:
            state = checkpointer.load_state()
        except ResumeRefused:
            raise
        except RunError as exc:  # nothing is written yet: the run's own job_status.json stays
            raise ResumeRefused(str(exc)) from exc
        check_resume_config(cfg, path)
        write_atomic(path / RUN_CONFIG, OmegaConf.to_yaml(cfg, resolve=True))  # a larger budget is recorded
    else:
        prepare_run_dir(path, bool(cfg.get("overwrite", False)))
        state = CheckpointState(next_steps_sample_s=float(tc.steps_csv_every_s))
        write_atomic(path / RUN_CONFIG, OmegaConf.to_yaml(cfg, resolve=True))
    max_frac = float(cfg.cognition.get("max_failure_fraction", 0.1))
    if resume and state.complete and state.uav_steps >= int(tc.total_uav_steps):  # a larger budget extends the run
        problem = checkpointer.verify_run_model(state)
        if problem:
            raise ResumeRefused(problem)
        check_completed_csvs(path, state)
        llm = dict(state.llm)  # training's counts; the evaluation's are added below or were recorded
        n_eval = evaluation_rows(path / "eval.csv", list(tc.eval_seeds))
        if n_eval is None:  # never evaluated, or the evaluation was interrupted: (re)do it
            n_eval = _evaluate_saved(cfg, path, use_saved_config=False, llm_stats=llm)
            _write_llm_counts(path, llm)
        else:
            llm = _read_llm_counts(path, llm)
        return {"uav_steps": state.uav_steps, "episodes": state.episodes_rows, "eval_episodes": n_eval,
                "wall_time_s": 0.0, "run_dir": str(path), "already_complete": True, "llm": llm,
                **llm_health(llm, max_frac)}

    transcript = path / "llm_transcript.jsonl"
    if resume:  # records of the rolled-back stretch (after the checkpoint) are dropped: one history
        from hetnet_uav.cognition.transcript import rollback_transcript

        rollback_transcript(transcript, state.outputs.get("llm_transcript.jsonl"))
    env = build_env(cfg, path)
    vec = build_vec_env(env)
    has_memory = bool(getattr(env, "edge_on", False)) and hasattr(env, "save_memory")
    base_llm = dict(state.llm) if resume else {}
    if resume:
        model = load_learner(cfg, checkpointer.resume_model_path, vec_env=vec, run_dir=path)
        replay = checkpointer.file("replay_buffer.pkl")
        if checkpointer.save_replay_buffer and replay.is_file():
            model.load_replay_buffer(str(replay))
        else:  # empty buffer: refill learning_starts transitions before the next update
            model.min_replay_transitions = max(int(cfg.learner.learning_starts), int(cfg.learner.batch_size))
        memory = checkpointer.file("memory.npz")
        if has_memory and "memory.npz" in state.files:
            try:
                env.load_memory(memory)
            except (OSError, ValueError, KeyError) as exc:
                raise RunError(f"cannot restore the few-shot memory from {memory}: {exc}") from exc
        model._last_obs = None  # fresh env: SB3 resets it in _setup_learn
        state.resumes += 1
    else:
        model = make_learner(cfg, vec, run_dir=path)
    vec.seed(_resume_seed(cfg, state.resumes))  # after the model: SB3 seeds the env with cfg.seed on setup

    clock = RunClock(cfg.scenario.num_uavs, env.dt_s)
    node_names = list(getattr(env, "node_names", []))
    try:
        ep_rec = EpisodeRecorder(path / "episodes.csv", run_meta(cfg, path, "train"),
                                 keep_rows=state.episodes_rows if resume else None,
                                 expect=state.outputs.get("episodes.csv") if resume else None)
        steps_tab = CsvTable(path / "steps.csv", steps_columns(node_names),
                             keep_rows=state.steps_rows if resume else None, monotone_column="global_step",
                             expect=state.outputs.get("steps.csv") if resume else None)
    except (OSError, ValueError) as exc:
        vec.close()
        if isinstance(exc, OSError) and exc.errno in STORAGE_ERRNOS:
            raise
        raise ResumeRefused(f"cannot resume the CSVs of {path}: {exc}") from exc
    stats = RunningStats()
    stats.episodes = ep_rec.rows
    total = int(tc.total_uav_steps)
    steps_cb = StepsCsvCallback(steps_tab, clock, vec, node_names,
                                {k: v for k, v in run_meta(cfg, path, "train").items()
                                 if k in ("run_id", "method", "seed")},
                                float(tc.steps_csv_every_s), state.next_steps_sample_s, stats)

    def llm_now() -> dict:
        return _merge_llm(base_llm, env.tier_stats() if hasattr(env, "tier_stats") else {})

    def current_state(complete: bool = False) -> CheckpointState:
        n = int(model.num_timesteps)
        state.uav_steps, state.global_step, state.sim_time_s = n, clock.global_step(n), clock.sim_time_s(n)
        state.episodes_rows, state.steps_rows = ep_rec.rows, steps_tab.rows
        state.next_steps_sample_s = steps_cb.next_sample_s
        state.total_uav_steps, state.complete = total, complete
        state.method, state.learner = str(cfg.method.name), str(cfg.learner.name)
        outputs = {}
        for name, table in (("episodes.csv", ep_rec.table), ("steps.csv", steps_tab)):
            size = table.size()
            outputs[name] = {"bytes": size, "sha256": sha256_file(table.path, limit=size)}
        tw = getattr(env, "transcript", None)
        if tw is not None and getattr(tw, "path", None) is not None:
            outputs["llm_transcript.jsonl"] = tw.position()  # active file's bytes and rotated segments
        state.outputs = outputs
        state.llm = llm_now()
        now = time.perf_counter()
        state.wall_time_s += now - seg[0]
        seg[0] = now
        return state

    extras = {"memory.npz": env.save_memory} if has_memory else {}

    def save(complete: bool) -> None:
        checkpointer.save(model, current_state(complete=complete), extras)

    reporter = ProgressReporter(total, start=state.uav_steps, mode=str(tc.progress),
                                log_every_s=float(tc.get("log_every_s", 10.0)), title=f"train {cfg.method.name}")
    callbacks = [EpisodeCsvCallback(ep_rec, clock, stats, vec), steps_cb,
                 CheckpointCallback(checkpointer, int(tc.checkpoint_every_uav_steps), current_state, extras),
                 ProgressCallback(reporter, stats)]
    remaining = max(total - int(state.uav_steps), 0)
    seg = [time.perf_counter()]
    try:
        with reporter:
            if remaining > 0:
                model.learn(total_timesteps=remaining, callback=callbacks, log_interval=10**9,
                            reset_num_timesteps=not resume, tb_log_name="run")
            reporter.update(int(model.num_timesteps), stats, force=True)
    except KeyboardInterrupt:
        try:
            save(complete=False)
        finally:
            ep_rec.close(), steps_tab.close(), vec.close()
        raise
    except BaseException:
        ep_rec.close(), steps_tab.close()
        try:
            vec.close()
        except Exception:  # noqa: BLE001 - the first error is the one to report
            pass
        raise
    save(complete=True)
    ep_rec.close(), steps_tab.close()
    llm = llm_now()
    breakers = env.breaker_state() if hasattr(env, "breaker_state") else None  # evaluation goes on from it
    vec.close()
    reporter.message(f"[train {cfg.method.name}] done: {model.num_timesteps} UAV steps, {stats.summary()}")
    n_eval = evaluate_model(cfg, model, path, llm_stats=llm, breakers=breakers)
    _write_llm_counts(path, llm)
    return {"uav_steps": int(model.num_timesteps), "episodes": int(stats.episodes), "eval_episodes": n_eval,
            "wall_time_s": time.perf_counter() - t0, "run_dir": str(path), "llm": llm, **llm_health(llm, max_frac)}


LLM_COUNTS = "llm_counts.json"  # the tiers' call counts of training + evaluation, for a later resume's summary


def _write_llm_counts(path: Path, llm: dict) -> None:
    """Record the finished run's LLM counts (the checkpoint holds training's only: it is written
    before the evaluation), so a resume of the completed run reports the same summary."""
    import json

    try:
        write_atomic(path / LLM_COUNTS, json.dumps(llm, sort_keys=True, default=float))
    except OSError:  # a summary aid, never worth failing a finished run for
        pass


def _read_llm_counts(path: Path, default: dict) -> dict:
    import json

    try:
        data = json.loads((path / LLM_COUNTS).read_text())
    except (OSError, ValueError):
        return default
    return data if isinstance(data, dict) else default


def check_completed_csvs(path: Path, state: CheckpointState) -> None:
    """A completed run's resume checks its CSVs as an unfinished run's does (field counts, ``episode``
    ids, ``global_step`` order, the recorded digests), without cutting them; :class:`ResumeRefused`."""
    for name, rows, id_col in (("episodes.csv", state.episodes_rows, "episode"),
                               ("steps.csv", state.steps_rows, None)):
        p = path / name
        if not p.is_file():
            if rows:
                raise ResumeRefused(f"cannot resume the CSVs of {path}: {p} is missing but the checkpoint "
                                    f"counts {rows} rows in it")
            continue
        if name == "episodes.csv":
            columns = EPISODE_COLUMNS
        else:  # steps.csv's node columns: whatever header the file has, checked row by row
            with open(p, newline="") as f:
                columns = tuple(next(csv.reader(f), []))
        try:
            CsvTable.verify_rows(p, rows, columns, id_column=id_col, monotone_column="global_step",
                                 expect=state.outputs.get(name))
        except (OSError, ValueError) as exc:
            raise ResumeRefused(f"cannot resume the CSVs of {path}: {exc}") from exc


def evaluation_rows(path: Path, seeds) -> int | None:
    """Rows of a *completed* evaluation file, or None when there is none to keep: the file is missing,
    or holds no row of some evaluation seed (an evaluation interrupted by an older version, which
    wrote eval.csv as it went; today's writes ``<name>.partial`` and renames it when done)."""
    if not path.is_file():
        return None
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            found = [row.get("seed") for row in reader]
    except (OSError, csv.Error, UnicodeDecodeError):
        return None
    have = {str(v) for v in found}
    if not found or any(str(int(s)) not in have for s in seeds):
        return None
    return len(found)


# ----------------------------------------------------------------------------- evaluation
def evaluate_model(cfg, model, run_dir: str | os.PathLike, llm_stats: dict | None = None,
                   breakers: dict | None = None, csv_name: str = "eval.csv",
                   trajectory_name: str = "eval_trajectory.npz", transcript: bool = True) -> int:
    """Greedy rollouts on ``train.eval_seeds`` for ``train.eval_duration_s`` each -> eval.csv (+ trajectory).

    The rows go to ``<csv_name>.partial`` as they are produced; it is renamed to ``csv_name`` once
    every seed is done, so ``eval.csv`` exists only for a completed evaluation (a resume redoes
    an interrupted one). ``llm_stats``: per-tier LLM counters, to which the evaluation's calls are
    added (in place). ``breakers``: the LLM tiers' circuit-breaker state to start from (training's),
    carried across seeds. ``transcript=False`` keeps the LLM calls' records in memory (an evaluation
    in another setting does not append to the run's ``llm_transcript.jsonl``).

    :return: number of eval.csv rows.
    """
    path = Path(run_dir)
    tc = cfg.train
    final = path / csv_name
    partial = path / f"{csv_name}.partial"
    rec = EpisodeRecorder(partial, run_meta(cfg, path, "eval"))
    seeds = list(tc.eval_seeds)
    # Progress in control steps of the evaluation windows (experiment/progress.py); the tail
    # that lets the window's last flights end shows as the window's last step.
    per_seed = max(1, int(round(float(tc.eval_duration_s) / float(cfg.physics.dt_s))))
    reporter = ProgressReporter(len(seeds) * per_seed, mode=str(tc.progress),
                                log_every_s=float(tc.get("log_every_s", 10.0)), title=f"eval {cfg.method.name}",
                                unit="control steps")
    count = [0, 0]  # seeds done, steps of this seed

    def on_step() -> None:
        count[1] += 1
        reporter.update(count[0] * per_seed + min(count[1], per_seed))

    try:
        with reporter:
            for k, seed in enumerate(seeds):
                env = build_env(cfg, path if transcript else None)
                if breakers is not None and hasattr(env, "load_breaker_state"):
                    env.load_breaker_state(breakers)
                try:
                    traj = TrajectoryRecorder(env) if k == 0 and bool(tc.get("eval_trajectory", True)) else None
                    n_steps = max(1, int(round(float(tc.eval_duration_s) / float(env.dt_s))))
                    count[1] = 0
                    if hasattr(model, "reset_acting_state"):
                        model.reset_acting_state()
                    act = greedy_act(model)
                    eps = float(tc.get("eval_motion_epsilon", 0.0))
                    if eps > 0.0:  # a diagnostic, off by default: the greedy policy is what is evaluated
                        act = motion_dither_act(act, eps, env.num_primitives, env.num_nodes, seed=int(seed))
                    rows = rollout(CountingEnv(env, on_step), act, int(seed), n_steps, trajectory=traj)
                    count[0] += 1
                    rec.meta["seed"] = int(seed)
                    rec.add(rows)
                    if traj is not None:
                        traj.save(path / trajectory_name)
                finally:
                    if llm_stats is not None and hasattr(env, "tier_stats"):
                        llm_stats.update(_merge_llm(llm_stats, env.tier_stats()))
                    breakers = env.breaker_state() if hasattr(env, "breaker_state") else breakers
                    env.close()
            reporter.update(len(seeds) * per_seed, force=True)
    finally:
        rec.close()
    os.replace(partial, final)  # the commit point of an evaluation
    traj_path = path / trajectory_name
    written = [final] + ([traj_path] if bool(tc.get("eval_trajectory", True)) and traj_path.is_file() else [])
    reporter.message(f"[eval {cfg.method.name}] wrote {rec.rows} rows: " + ", ".join(str(p.resolve()) for p in written))
    return rec.rows


#: Keys ``uav-hier eval`` takes from the command line into the run's own config, into eval.csv.
EVAL_KNOBS = ("train.eval_seeds", "train.eval_duration_s", "train.eval_trajectory", "train.torch_threads",
              "train.device", "train.progress", "train.log_every_s")

#: Keys that act when the policy acts (factory.configure_acting, the evaluation's motion dither), so an
#: evaluation in another setting can change them.
EVAL_ACTING_LEARNER = ("learner.shield.", "learner.tele_", "train.eval_motion_epsilon")

#: Keys an evaluation in another setting cannot change, and why (the others are applied, then checked
#: against the saved model's observation and action spaces).
EVAL_FIXED = (
    ("method.", "the method is the run's own (its tiers were trained with it); train a run of that method"),
    ("learner.", ("the learner's architecture and training keys are the saved model's; only learner.shield.* "
                  "and learner.tele_* act at evaluation")),
    ("train.", ("a training key does not act in an evaluation (train.eval_seeds, eval_duration_s, "
                "eval_trajectory, eval_motion_epsilon, torch_threads, device, progress, log_every_s do)")),
    ("seed", "an evaluation flies train.eval_seeds"),
    ("resume", "not an evaluation setting"),
    ("overwrite", "not an evaluation setting"),
)


def eval_setting_changes(run_dir: str | os.PathLike, saved_overrides: list[str], knob_overrides: list[str],
                         setting_overrides: list[str]) -> dict:
    """``{key: value}`` that ``setting_overrides`` (``uav-hier eval``'s overrides beyond the
    evaluation knobs) change in the run's own config: every key under an override's key (a leaf,
    or a group such as ``llm``) whose value differs from the trained run's, and every key the
    overrides change through interpolations (composing the run's overrides with and without them).
    Raises a one-line :class:`RunError` naming a key an evaluation cannot change (:data:`EVAL_FIXED`)."""
    from hetnet_uav.config import compose

    trained = saved_run_config(Path(run_dir))
    base = compose(saved_overrides + knob_overrides, validate=False)
    new = compose(saved_overrides + knob_overrides + setting_overrides, validate=False)
    old_flat = dict(_flat(OmegaConf.to_container(base, resolve=True)))
    new_flat = dict(_flat(OmegaConf.to_container(new, resolve=True)))
    run_flat = dict(_flat(OmegaConf.to_container(trained, resolve=True))) if trained is not None else old_flat
    named = [o.split("=", 1)[0].lstrip("+~").replace("/", ".") for o in setting_overrides]
    keys = {k for k in set(old_flat) | set(new_flat) if old_flat.get(k) != new_flat.get(k)}
    keys |= {k for k in new_flat if any(k == n or k.startswith(n + ".") for n in named)
             and new_flat.get(k) != run_flat.get(k)}
    changes = {}
    # a changed method is named first: it explains the rest
    for key in sorted(keys, key=lambda k: (not k.startswith("method."), k)):
        if key in EVAL_KNOBS or key == "run_dir" or new_flat.get(key) == run_flat.get(key):
            continue
        if key.startswith(EVAL_ACTING_LEARNER):
            changes[key] = new_flat.get(key)
            continue
        for prefix, why in EVAL_FIXED:
            if key == prefix or (prefix.endswith(".") and key.startswith(prefix)):
                raise RunError(f"eval cannot apply {key} ({run_flat.get(key)!r} -> {new_flat.get(key)!r}): "
                               f"{why}")
        changes[key] = new_flat.get(key)
    return changes


def eval_slug(setting_overrides: list[str]) -> str:
    """The file stem of an evaluation in another setting: ``eval_<overrides>`` with ``=`` as ``-``
    (``eval_learner.shield.enabled-false``); long ones end in a digest of the whole text."""
    import hashlib
    import re

    text = "_".join(o.lstrip("+~") for o in setting_overrides)
    slug = re.sub(r"[^A-Za-z0-9._-]+", "-", text.replace("=", "-")).strip("-") or "setting"
    if len(slug) > 80:
        slug = slug[:70] + "-" + hashlib.sha256(text.encode()).hexdigest()[:8]
    return f"eval_{slug}"


def _apply(cfg, changes: dict):
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    for key, value in changes.items():
        OmegaConf.update(out, key, value, force_add=True)
    return out


def _spaces(cfg) -> tuple:
    from hetnet_uav.env.core import SwarmEnv

    env = SwarmEnv(cfg)
    try:
        return tuple(env.observation_space.shape), int(env.action_space.n)
    finally:
        env.close()


def check_eval_spaces(trained_cfg, changes: dict, model) -> None:
    """Refuse (one line, naming the key) a setting whose env has another observation or action size
    than the saved model's: such an override cannot be applied, and is never ignored."""
    want = (tuple(model.observation_space.shape), int(model.action_space.n))
    if _spaces(_apply(trained_cfg, changes)) == want:
        return
    culprits = [k for k in changes if _spaces(_apply(trained_cfg, {k: changes[k]})) != want] or list(changes)
    got = _spaces(_apply(trained_cfg, {culprits[0]: changes[culprits[0]]}))
    shown = ", ".join(f"{k}={changes[k]!r}" for k in culprits)
    raise RunError(f"eval cannot apply {shown}: it changes the network's input/output (observation {got[0]}, "
                   f"{got[1]} actions; the saved model has observation {want[0]}, {want[1]} actions); "
                   "train a run in that setting")


def _saved_config(cfg, path: Path):
    """The run's own config (run_config.yaml or .hydra/config.yaml) with ``cfg``'s eval settings."""
    saved = saved_run_config(path)
    if saved is None:
        return cfg
    OmegaConf.set_struct(saved, False)
    for key in ("eval_seeds", "eval_duration_s", "eval_trajectory", "torch_threads", "device", "eval_motion_epsilon"):
        if key in cfg.train:
            saved.train[key] = cfg.train[key]
    return saved


def evaluate_run(cfg, run_dir: str | os.PathLike, use_saved_config: bool = True, setting: dict | None = None,
                 setting_overrides: list[str] | None = None) -> int:
    """Evaluate the saved ``model.zip`` of ``run_dir``: rewrite eval.csv and eval_trajectory.npz.

    The scenario / method / learner come from the run's saved config; the evaluation
    seeds and duration from ``cfg`` (so ``uav-hier eval run_dir=... train.eval_seeds=[..]`` works).
    ``setting`` (``{key: value}``, :func:`eval_setting_changes` of the command line's
    ``setting_overrides``) evaluates in another setting: the values are applied to the run's
    config, the env's observation and action sizes must match the model's (else a one-line
    :class:`RunError` names the key), and the rows go to ``eval_<slug>.csv`` beside
    ``eval_<slug>.yaml`` (the overrides, the changed keys, shield counts); the run's eval.csv is
    left as it is. ``model.zip`` is checked against the checkpoint first (a damaged one is named,
    with the intact copy under ``checkpoints/``); the run directory is locked while evaluating.

    :return: number of rows written.
    :raises RunError: ``run_dir`` missing, busy, or without an intact ``model.zip``; an override
        that cannot be applied.
    """
    if run_dir is None:
        raise RunError("eval needs run_dir=<a training run directory>")
    path = Path(run_dir)
    if not path.is_dir():
        raise RunError(f"run_dir={path} does not exist")
    saved = _saved_config(cfg, path) if use_saved_config else cfg
    setting = dict(setting or {})
    names = {}
    if setting or setting_overrides:
        setting_overrides = list(setting_overrides or [f"{k}={v}" for k, v in setting.items()])
        stem = eval_slug(setting_overrides)
        names = {"csv_name": f"{stem}.csv", "trajectory_name": f"{stem}_trajectory.npz"}
    if bool(saved.method.get("reference", False)):  # a reference run: roll its policy out again
        from .reference import evaluate_reference

        check_run_dir(path)
        with RunLock(path):
            run_cfg = _apply(saved, setting) if names else saved
            n = evaluate_reference(run_cfg, path, build_env, run_meta, **names)
            if names:
                _write_eval_sidecar(path, names["csv_name"], saved, run_cfg, setting, setting_overrides, None)
            return n
    if not (path / "model.zip").is_file():
        raise RunError(f"run_dir={path} has no model.zip (no checkpoint to evaluate)")
    check_run_dir(path)
    with RunLock(path):
        try:
            return _evaluate_saved(cfg, path, use_saved_config, setting=setting,
                                   setting_overrides=setting_overrides, names=names)
        except OSError as exc:
            if exc.errno in STORAGE_ERRNOS:
                raise StorageError(f"writing {exc.filename or path} failed: {exc.strerror or exc}") from exc
            raise


def _write_eval_sidecar(path: Path, csv_name: str, trained_cfg, run_cfg, setting: dict,
                        setting_overrides: list[str] | None, model) -> Path:
    """``eval_<slug>.yaml``: what this evaluation changed against the trained run, and the shield's counts."""
    trained = dict(_flat(OmegaConf.to_container(trained_cfg, resolve=True)))
    shield = getattr(model, "shield", None)
    info = {
        "eval_csv": csv_name,
        "overrides": list(setting_overrides or []),
        "changed": {k: {"trained": trained.get(k), "eval": v} for k, v in setting.items()},
        "eval_seeds": [int(v) for v in run_cfg.train.eval_seeds],
        "eval_duration_s": float(run_cfg.train.eval_duration_s),
        "shield": None if shield is None else {"decisions": int(shield.n_decisions),
                                               "replaced": int(shield.n_replaced)},
        "llm_transcript": "not written (an evaluation in another setting leaves the run's transcript alone)",
    }
    out = path / (Path(csv_name).stem + ".yaml")
    write_atomic(out, OmegaConf.to_yaml(OmegaConf.create(info)))
    return out


def _evaluate_saved(cfg, path: Path, use_saved_config: bool = True, llm_stats: dict | None = None,
                    setting: dict | None = None, setting_overrides: list[str] | None = None,
                    names: dict | None = None) -> int:
    checkpointer = Checkpointer(path)
    if checkpointer.exists():
        try:
            checkpointer.state = checkpointer.read_pointer()
        except RunError:
            checkpointer.state = None
    problem = checkpointer.verify_run_model()
    if problem:
        raise RunError(problem)
    run_cfg = _saved_config(cfg, path) if use_saved_config else cfg
    trained_cfg = run_cfg
    set_torch_threads(run_cfg)
    try:
        model = load_learner(run_cfg, path / "model.zip")
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, OSError) and exc.errno in STORAGE_ERRNOS:
            raise
        raise RunError(f"cannot load {path / 'model.zip'}: {type(exc).__name__}: {str(exc).splitlines()[0]}") from exc
    if not names:
        return evaluate_model(run_cfg, model, path, llm_stats=llm_stats)
    from hetnet_uav.learn.factory import configure_acting, eval_alpha

    if setting:
        check_eval_spaces(trained_cfg, setting, model)
    run_cfg = _apply(trained_cfg, setting)
    configure_acting(model, run_cfg)  # the shield, hysteresis and time-to-trigger of the evaluation's setting
    if hasattr(model, "set_eval_weights"):
        model.set_eval_weights(eval_alpha(run_cfg))
    n = evaluate_model(run_cfg, model, path, llm_stats=llm_stats, transcript=False, **(names or {}))
    _write_eval_sidecar(path, names["csv_name"], trained_cfg, run_cfg, setting, setting_overrides, model)
    return n
