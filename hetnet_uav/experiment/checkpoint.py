"""Checkpoints of a run, written as one atomic step, and the run directory's lock.

A checkpoint is a directory ``checkpoints/ckpt_<uav_steps>/`` holding ``model.zip`` (SB3
format), ``memory.npz`` (the edge agents' few-shot memory, hierarchical methods),
``replay_buffer.pkl`` (only with ``train.save_replay_buffer``) and ``state.json`` (the
progress metadata plus the size and SHA-256 of every file). It is written in this order:

1. everything into ``checkpoints/.tmp-<uav_steps>-<pid>/`` (files fsync'ed);
2. that directory renamed to ``checkpoints/ckpt_<uav_steps>/`` (atomic);
3. the pointer ``checkpoint.json`` replaced (write to a temporary name, fsync, rename): it
   is the commit point, naming the directory and its files' sizes and digests;
4. ``model.zip`` in the run directory replaced by a hard link (or copy) of the checkpoint's
   model, for ``uav-hier eval`` / ``render`` and other tools.

A kill or a full disk at any point leaves the previous pointer and its directory intact:
a resume reads the pointer, verifies every file it names, removes leftover temporary
directories and continues from there. ``checkpoint.json`` also records the byte length and
digest of ``episodes.csv`` / ``steps.csv`` and the byte length of ``llm_transcript.jsonl``
at the checkpoint, so that a resume can check the CSV rows it keeps and cut the transcript
back to the same moment. Older checkpoints stay as history (their replay buffers are
removed: only the newest is kept).

:class:`RunLock` is an exclusive ``flock`` on ``<run_dir>/.lock`` held for a job's lifetime:
a second job writing into the same directory stops with one line instead of interleaving
its rows with the first one's.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Optional

from hetnet_uav.config import UserError

CHECKPOINTS = "checkpoints"
POINTER = "checkpoint.json"
STATE = "state.json"
_CKPT_RE = re.compile(r"^ckpt_(\d+)(?:\.(\d+))?$")


class RunError(UserError):
    """A run directory problem (unwritable, no checkpoint to resume, ...). ``str()`` is one line."""


class RunDirBusy(RunError):
    """Another job holds the run directory's lock (its files are not this job's to touch)."""


class RunDirTaken(RunError):
    """The run directory already holds a run, and neither ``resume`` nor ``overwrite`` was given."""


class ResumeRefused(RunError):
    """``resume=true`` refused before anything was written (a changed config, a damaged checkpoint or
    CSV): the run's ``job_status.json`` describes the run, not this refusal, and is left as it was."""


class StorageError(RunError):
    """Writing the run directory failed (disk full, read-only file system, I/O error)."""


def sh(path) -> str:
    """``path`` quoted for a POSIX shell (unchanged when it needs no quoting): every path the tool
    prints in a command can be pasted into the next command as it is."""
    import shlex

    return shlex.quote(str(path))


def restart_command(run_dir: Path) -> str:
    """``uav-hier train <the run's own overrides> overwrite=true hydra.run.dir=DIR``, shell-quoted: the
    command that starts a run again in its directory (when nothing of it can be resumed)."""
    overrides: list[str] = []
    saved = Path(run_dir) / ".hydra" / "overrides.yaml"
    if saved.is_file():
        try:
            from omegaconf import OmegaConf

            overrides = [str(o) for o in OmegaConf.load(saved)
                         if not str(o).startswith(("resume=", "run_dir=", "overwrite="))]
        except Exception:  # noqa: BLE001 - a damaged overrides.yaml: the command without them
            overrides = []
    words = ["uav-hier", "train", *overrides, "overwrite=true", f"hydra.run.dir={Path(run_dir).absolute()}"]
    return " ".join(sh(w) for w in words)


STORAGE_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EIO, errno.EACCES, errno.EPERM}


def storage_error(exc: OSError, run_dir, what: str = "writing") -> StorageError:
    """One line for an OSError of the run directory."""
    name = exc.filename or run_dir
    return StorageError(f"{what} {name} failed: {exc.strerror or exc} (errno {exc.errno}); "
                        f"output directory {run_dir}")


@dataclass
class CheckpointState:
    """Progress metadata of ``checkpoint.json`` (and of each checkpoint's ``state.json``)."""

    uav_steps: int = 0  # UAV transitions trained (SB3 num_timesteps)
    global_step: int = 0  # vector (swarm) steps
    sim_time_s: float = 0.0
    episodes_rows: int = 0  # rows of episodes.csv belonging to this checkpoint
    steps_rows: int = 0  # rows of steps.csv
    next_steps_sample_s: float = 0.0
    total_uav_steps: int = 0
    complete: bool = False  # training budget reached
    resumes: int = 0
    method: str = ""
    learner: str = ""
    model: str = "model.zip"
    wall_time_s: float = 0.0
    saved_at: str = ""
    dir: str = ""  # the checkpoint directory, relative to the run directory ("" = legacy layout)
    files: dict = field(default_factory=dict)  # name -> {"bytes", "sha256"} of the checkpoint's files
    outputs: dict = field(default_factory=dict)  # episodes.csv / steps.csv / llm_transcript.jsonl at the checkpoint
    llm: dict = field(default_factory=dict)  # LLM call counters of the run so far (per tier)
    extra: dict = field(default_factory=dict)


def sha256_file(path: Path, limit: Optional[int] = None) -> str:
    """SHA-256 of the file (of its first ``limit`` bytes)."""
    h = hashlib.sha256()
    left = limit
    with open(path, "rb") as f:
        while True:
            chunk = f.read(1 << 20 if left is None else min(1 << 20, left))
            if not chunk:
                break
            h.update(chunk)
            if left is not None:
                left -= len(chunk)
                if left <= 0:
                    break
    return h.hexdigest()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically: a temporary file in the same directory, fsync'ed,
    then renamed over ``path``. On any error the old file is left as it was (never empty)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)


def write_json_atomic(path: str | os.PathLike, obj) -> None:
    write_atomic(path, json.dumps(obj, indent=2) + "\n")


class Checkpointer:
    """Writes and reads the checkpoints of one run directory (module doc)."""

    def __init__(self, run_dir: str | os.PathLike, keep_history: bool = True, save_replay_buffer: bool = False):
        self.run_dir = Path(run_dir)
        self.keep_history, self.save_replay_buffer = keep_history, save_replay_buffer
        self.model_path = self.run_dir / "model.zip"
        self.meta_path = self.run_dir / POINTER
        self.history = self.run_dir / CHECKPOINTS
        self.replay_path = self.history / "replay_buffer.pkl"  # legacy layout
        self.state: Optional[CheckpointState] = None  # the state of the pointer, once read or written

    # ------------------------------------------------------------------ hooks
    def _stage(self, name: str) -> None:
        """Called after each step of :meth:`save` (a seam for fault-injection tests)."""

    # ------------------------------------------------------------------ reading
    def exists(self) -> bool:
        return self.meta_path.is_file()

    def checkpoint_dir(self, state: Optional[CheckpointState] = None) -> Path:
        state = state or self.state
        return self.run_dir / state.dir if state is not None and state.dir else self.run_dir

    def file(self, name: str, state: Optional[CheckpointState] = None) -> Path:
        """Path of a checkpoint file (``model.zip``, ``memory.npz``, ``replay_buffer.pkl``)."""
        state = state or self.state
        if state is not None and state.dir:
            return self.checkpoint_dir(state) / name
        return self.replay_path if name == "replay_buffer.pkl" else self.run_dir / name

    @property
    def resume_model_path(self) -> Path:
        return self.file("model.zip")

    def read_pointer(self) -> CheckpointState:
        if not self.meta_path.is_file():
            hint = self._intact_hint()
            if hint:  # the pointer is lost but its checkpoints are not: say how to put one back
                raise RunError(f"resume=true but {self.meta_path} is missing{hint}")
            raise RunError(f"resume=true but {self.run_dir} holds no checkpoint (the run stopped before its "
                           f"first one): start it again with: {restart_command(self.run_dir)}")
        try:
            data = json.loads(self.meta_path.read_text())
            if not isinstance(data, dict):
                raise ValueError("not a JSON object")
        except (OSError, ValueError) as exc:
            raise RunError(f"cannot read {self.meta_path}: {exc}{self._intact_hint()}") from exc
        known = set(CheckpointState.__dataclass_fields__)
        return CheckpointState(**{k: v for k, v in data.items() if k in known})

    def load_state(self) -> CheckpointState:
        """The pointer's state, after verifying every file it names; removes leftover temporary
        directories of an interrupted save. Raises a one-line :class:`RunError` otherwise."""
        state = self.read_pointer()
        self.state = state
        self.cleanup_tmp()
        if state.dir:
            problem = self.verify(state)
            if problem:
                raise RunError(f"{problem}{self._intact_hint(exclude=self.checkpoint_dir(state))}")
        elif not self.model_path.is_file():
            raise RunError(f"resume=true but {self.model_path} is missing (checkpoint.json without its model)")
        else:
            problem = zip_problem(self.model_path)
            if problem:
                raise RunError(f"{self.model_path} is {problem}{self._intact_hint()}")
        return state

    def verify(self, state: CheckpointState) -> str:
        """'' if every file of the checkpoint matches its recorded size and digest, else one line."""
        d = self.checkpoint_dir(state)
        if not d.is_dir():
            return f"checkpoint.json names {d}, which does not exist"
        for name, rec in sorted(state.files.items()):
            problem = _file_problem(d / name, rec)
            if problem:
                return f"checkpoint file {d / name} {problem}"
        return ""

    def verify_run_model(self, state: Optional[CheckpointState] = None) -> str:
        """'' if ``<run_dir>/model.zip`` is the checkpoint's model, else one line naming a good copy."""
        state = state or self.state
        if state is None or not state.dir or "model.zip" not in state.files:
            if not self.model_path.is_file():
                return f"{self.model_path} is missing"
            problem = zip_problem(self.model_path)
            return f"{self.model_path} is {problem}{self._intact_hint()}" if problem else ""
        problem = _file_problem(self.model_path, state.files["model.zip"])
        if not problem:
            return ""
        copy = self.checkpoint_dir(state) / "model.zip"
        if not _file_problem(copy, state.files["model.zip"]):
            return (f"{self.model_path} {problem}; the checkpoint's copy {copy} is intact: "
                    f"cp {sh(copy)} {sh(self.model_path)}")
        return f"{self.model_path} {problem}{self._intact_hint()}"

    def restore_run_model(self, state: Optional[CheckpointState] = None) -> bool:
        """Relink ``<run_dir>/model.zip`` to the checkpoint's model when it differs (True if done)."""
        state = state or self.state
        if state is None or not state.dir or "model.zip" not in state.files:
            return False
        if not _file_problem(self.model_path, state.files["model.zip"]):
            return False
        self._link_model(self.checkpoint_dir(state) / "model.zip")
        return True

    def intact_checkpoints(self, exclude: Optional[Path] = None) -> list[Path]:
        """Checkpoint directories whose ``state.json`` and files verify, newest first."""
        out = []
        for d in sorted(self._ckpt_dirs(), key=_ckpt_key, reverse=True):
            if exclude is not None and d.resolve() == Path(exclude).resolve():
                continue
            try:
                data = json.loads((d / STATE).read_text())
                files = data.get("files", {})
            except (OSError, ValueError, AttributeError):
                continue
            if files and all(not _file_problem(d / n, r) for n, r in files.items()):
                out.append(d)
        return out

    def _intact_hint(self, exclude: Optional[Path] = None) -> str:
        good = self.intact_checkpoints(exclude)
        if good:
            return (f"; intact checkpoints: {', '.join(str(g.relative_to(self.run_dir)) for g in good[:3])} "
                    f"(to continue from {good[0].name}: cp {sh(good[0] / STATE)} {sh(self.meta_path)}, then "
                    f"uav-hier train resume=true run_dir={sh(self.run_dir)})")
        legacy = sorted(self.history.glob("model_*.zip")) if self.history.is_dir() else []
        legacy = [p for p in legacy if not zip_problem(p)]
        if legacy:
            return f"; intact copies in {self.history}: {', '.join(p.name for p in legacy[-3:])}"
        return ""

    def _ckpt_dirs(self) -> list[Path]:
        if not self.history.is_dir():
            return []
        return [p for p in self.history.iterdir() if p.is_dir() and _CKPT_RE.match(p.name)]

    def cleanup_tmp(self) -> None:
        """Remove temporary directories left by a save that was interrupted."""
        if self.history.is_dir():
            for p in self.history.glob(".tmp-*"):
                shutil.rmtree(p, ignore_errors=True)

    def state_hint(self) -> str:
        """One clause on what a resume would continue from (for error messages)."""
        try:
            state = self.read_pointer()
        except RunError:
            return f"no checkpoint in {self.run_dir} yet"
        return (f"the last checkpoint ({state.uav_steps} UAV steps) is intact: free space or fix the directory, "
                f"then: uav-hier train resume=true run_dir={sh(self.run_dir)}")

    # ------------------------------------------------------------------ writing
    def save(self, model, state: CheckpointState, extras: Optional[Mapping[str, Callable[[Path], None]]] = None) -> None:
        """Write a checkpoint of ``model`` + ``state`` (+ ``extras``: file name -> writer) as one
        atomic step (module doc). ``state.saved_at``, ``dir`` and ``files`` are set here.

        Raises :class:`StorageError` (one line) when the disk is full or read-only; the
        previous checkpoint stays the current one.
        """
        state.saved_at = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        tmp = self.history / f".tmp-{state.uav_steps}-{os.getpid()}"
        try:
            self.history.mkdir(exist_ok=True)
            if tmp.exists():
                shutil.rmtree(tmp)
            tmp.mkdir()
            model.save(str(tmp / "model.zip"))
            self._stage("model")
            for name, writer in (extras or {}).items():
                writer(tmp / name)
                self._stage(name)
            if self.save_replay_buffer and getattr(model, "replay_buffer", None) is not None:
                model.save_replay_buffer(str(tmp / "replay_buffer.pkl"))
                self._stage("replay_buffer.pkl")
            files = {}
            for p in sorted(tmp.iterdir()):
                with open(p, "rb") as f:
                    os.fsync(f.fileno())
                files[p.name] = {"bytes": p.stat().st_size, "sha256": sha256_file(p)}
            final = self._free_name(state.uav_steps)
            state.dir, state.files = str(final.relative_to(self.run_dir)), files
            data = json.dumps(asdict(state), indent=2) + "\n"
            with open(tmp / STATE, "w") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            _fsync_dir(tmp)
            self._stage("staged")
            os.rename(tmp, final)
            _fsync_dir(self.history)
            self._stage("renamed")
            write_atomic(self.meta_path, data)  # the commit point
            self._stage("pointer")
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            if exc.errno in STORAGE_ERRNOS:
                raise StorageError(f"checkpoint at {state.uav_steps} UAV steps not written: "
                                   f"{exc.strerror or exc} ({exc.filename or tmp}); the previous checkpoint "
                                   f"in {self.meta_path} is intact") from exc
            raise
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        self.state = state
        try:
            self._link_model(final / "model.zip")
            self._stage("linked")
            self._prune(final)
        except OSError as exc:  # the checkpoint is committed; only the convenience copy failed
            if exc.errno in STORAGE_ERRNOS:
                raise StorageError(f"checkpoint at {state.uav_steps} UAV steps is written, but {self.model_path} "
                                   f"could not be updated: {exc.strerror or exc}") from exc
            raise

    def _free_name(self, uav_steps: int) -> Path:
        final = self.history / f"ckpt_{int(uav_steps)}"
        k = 1
        while final.exists():  # the same step saved twice (interrupt right after a periodic save)
            final = self.history / f"ckpt_{int(uav_steps)}.{k}"
            k += 1
        return final

    def _link_model(self, source: Path) -> None:
        tmp = self.run_dir / f".model.{os.getpid()}.tmp.zip"
        try:
            if tmp.exists():
                tmp.unlink()
            try:
                os.link(source, tmp)
            except OSError as exc:
                if exc.errno in (errno.ENOSPC, errno.EROFS, errno.EDQUOT):
                    raise
                shutil.copyfile(source, tmp)
            os.replace(tmp, self.model_path)
        except BaseException:
            try:
                tmp.unlink()
            except OSError:
                pass
            raise

    def _prune(self, current: Path) -> None:
        """Keep only the newest replay buffer; without history, only the current checkpoint."""
        for d in self._ckpt_dirs():
            if d == current:
                continue
            if not self.keep_history:
                shutil.rmtree(d, ignore_errors=True)
            elif (d / "replay_buffer.pkl").exists():
                (d / "replay_buffer.pkl").unlink()
                try:  # its state.json no longer lists the buffer: that checkpoint stays verifiable
                    data = json.loads((d / STATE).read_text())
                    data.get("files", {}).pop("replay_buffer.pkl", None)
                    write_atomic(d / STATE, json.dumps(data, indent=2) + "\n")
                except (OSError, ValueError):
                    pass


def _ckpt_key(path: Path) -> tuple[int, int]:
    m = _CKPT_RE.match(path.name)
    return (int(m.group(1)), int(m.group(2) or 0)) if m else (-1, -1)


def _file_problem(path: Path, rec: Mapping) -> str:
    if not path.is_file():
        return "is missing"
    size = path.stat().st_size
    if size != int(rec.get("bytes", -1)):
        return f"is damaged ({size} bytes, the checkpoint recorded {rec.get('bytes')})"
    if rec.get("sha256") and sha256_file(path) != rec["sha256"]:
        return "is damaged (its SHA-256 differs from the one the checkpoint recorded)"
    return ""


def zip_problem(path: Path) -> str:
    """'' if ``path`` is a readable zip archive, else what is wrong (legacy checkpoints)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as exc:
        return f"unreadable ({type(exc).__name__}: {exc}); truncated or not a model file"
    return f"damaged (member {bad} fails its CRC)" if bad else ""


class RunLock:
    """Exclusive lock on ``<run_dir>/.lock`` (``flock``), held from :meth:`acquire` to :meth:`release`."""

    def __init__(self, run_dir: str | os.PathLike):
        self.path = Path(run_dir) / ".lock"
        self._fh = None

    def acquire(self) -> "RunLock":
        import fcntl

        fh = open(self.path, "a+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise RunDirBusy(f"run directory {self.path.parent} is in use by another job ({holder}); "
                                 "two jobs must not write one run directory: wait for it to end, or use "
                                 "another directory") from exc
            raise
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {os.uname().nodename}\n")
        fh.flush()
        self._fh = fh
        return self

    def release(self) -> None:
        if self._fh is not None:
            try:
                self._fh.seek(0)
                self._fh.truncate()
            except OSError:
                pass
            self._fh.close()  # closing drops the flock
            self._fh = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
