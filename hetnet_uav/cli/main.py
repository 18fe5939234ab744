"""``uav-hier <command> [hydra overrides…]`` — the command-line entry point.

``train``, ``eval`` and ``render`` are Hydra apps over ``conf/`` (so ``-m`` multirun,
``--cfg job``, overrides and shell completion work as in any Hydra app); ``figures`` and
``bench`` take ordinary flags. Every config is validated before a job starts; a user's
mistake prints one line and exits 2, never a traceback (``HETNET_DEBUG=1`` shows it).

Exit codes (docs/outputs.md): 0 completed (also ``completed_degraded`` within
``cognition.max_failure_fraction``), 1 an unexpected error, 2 a user or run-directory
error (bad value, unwritable / full / busy directory, refused resume), 3 a layer not
built, 4 completed but an LLM tier's failure fraction exceeded
``cognition.max_failure_fraction`` (a sweep: some job completed degraded), 5 a sweep in which
some job failed, was refused or interrupted, 130 interrupted (Ctrl-C), 143 terminated
(SIGTERM, handled as Ctrl-C: a checkpoint and a status). ``job_status.json`` is written
atomically (never empty). Paths are quoted where printed in a command (for the shell) and
where handed to Hydra (for its override grammar).
"""

from __future__ import annotations

import functools
import json
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Callable, List

from hetnet_uav import __version__

COMMANDS = {
    "train": "train one method on one scenario (Hydra app; -m sweeps)",
    "eval": "evaluate a saved run: uav-hier eval run_dir=DIR",
    "figures": "regenerate the paper's Fig. 3a-d and summary tables from run directories",
    "bench": "benchmarks: uav-hier bench {sim,radio,env,train,llm,references,learn} [--json]",
    "render": "3D plot / GIF of a run's evaluation episode: uav-hier render run_dir=DIR",
    "reproduce": "the paper's Fig. 3a-d, resumable: uav-hier reproduce {smoke,quick,paper} [--launcher ray]",
}

USAGE = "usage: uav-hier <command> [options | hydra overrides...]\n\ncommands:\n" + "\n".join(
    f"  {name:<10} {text}" for name, text in COMMANDS.items()
) + "\n\n'uav-hier <command> --help' for one command's help; Hydra commands also take --cfg job, -m, --info."

EXIT_USER_ERROR = 2
EXIT_NOT_BUILT = 3
EXIT_DEGRADED = 4
EXIT_SWEEP_FAILED = 5
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143  # 128 + SIGTERM, as a shell reports it


class Terminated(KeyboardInterrupt):
    """SIGTERM (SLURM, Ray, ``timeout`` send it first): handled as Ctrl-C is, with a checkpoint and
    ``job_status.json`` ``interrupted``; the exit code is 143."""


def _on_sigterm(signum, frame) -> None:
    import signal

    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one checkpoint: a second SIGTERM cannot cut it short
    raise Terminated()


def _install_sigterm():
    """SIGTERM -> :class:`Terminated` in this (main) thread; returns the previous handler (None: not
    installed, outside the main thread)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _on_sigterm)


def _err(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _sh(path) -> str:
    from hetnet_uav.experiment.checkpoint import sh

    return sh(path)


def _debug() -> bool:
    return os.environ.get("HETNET_DEBUG", "") not in ("", "0")


def _report(exc: BaseException, command: str) -> int:
    """Print one line for an exception and return the exit code."""
    from hetnet_uav.config import UserError, one_line_error

    if isinstance(exc, BrokenPipeError):  # output piped into head / less that closed early
        return 0
    if _debug():
        traceback.print_exc()
    if isinstance(exc, UserError):
        _err(f"uav-hier {command}: {one_line_error(exc) if 'config error' in str(exc) else exc}")
        return EXIT_USER_ERROR
    first = (str(exc).strip().splitlines() or [""])[0]
    _err(f"uav-hier {command}: error: {type(exc).__name__}: {first} (HETNET_DEBUG=1 shows the traceback)")
    return 1


# --------------------------------------------------------------------------- Hydra commands
def _task_train(cfg) -> dict:
    from hetnet_uav.experiment.runner import run_experiment

    return run_experiment(cfg, run_dir=os.getcwd())


def _write_status(path: Path, status: dict) -> None:
    """``job_status.json``, atomically; a failure to write it is reported in one line (the old file stays)."""
    from hetnet_uav.experiment.checkpoint import write_json_atomic

    try:
        write_json_atomic(path, status)
    except OSError as exc:
        _err(f"uav-hier: could not write {path}: {exc.strerror or exc} (the previous status file, if any, is kept)")


def _final_status(summary) -> tuple[dict, int]:
    """job_status.json content and exit code of a finished training job."""
    if not isinstance(summary, dict):
        return {"status": "completed"}, 0
    status = {"status": summary.get("status", "completed")}
    for key in ("uav_steps", "episodes", "eval_episodes"):
        if key in summary:
            status[key] = summary[key]
    if summary.get("llm"):
        status["llm"] = summary["llm"]
        status["failure_fraction"] = summary.get("failure_fraction", {})
        status["max_failure_fraction"] = summary.get("max_failure_fraction")
    code = EXIT_DEGRADED if summary.get("exceeded") else 0
    if code:
        status["exit_code"] = code
    return status, code


def _task_eval(cfg, setting: dict | None = None, setting_overrides: List[str] | None = None) -> dict:
    from hetnet_uav.experiment.runner import eval_slug, evaluate_run

    n = evaluate_run(cfg, run_dir=cfg.run_dir, setting=setting, setting_overrides=setting_overrides)
    name = f"{eval_slug(setting_overrides)}.csv" if setting_overrides else "eval.csv"
    return {"eval_episodes": n, "eval_csv": name}


def _eval_setting(argv: List[str]) -> tuple[dict, List[str]] | str:
    """``({key: value}, overrides)`` of ``uav-hier eval``'s overrides beyond the evaluation knobs
    (another setting: shield, M, LLM backend, radio ...), or a one-line error naming a key it cannot apply."""
    from hetnet_uav.config import UserError, one_line_error
    from hetnet_uav.experiment.runner import EVAL_KNOBS, eval_setting_changes

    def key(a: str) -> str:
        return a.split("=", 1)[0].lstrip("+~")

    overrides = [a for a in argv if "=" in a and not a.startswith("-") and key(a) != "run_dir"]
    knobs = [a for a in overrides if key(a) in EVAL_KNOBS]
    settings = [a for a in overrides
                if key(a) not in EVAL_KNOBS and not key(a).startswith(("hydra.", "hydra/"))]
    if not settings:
        return {}, []
    saved = [o for o in _saved_overrides(argv, keep_given=True)]
    given_knobs = {key(a) for a in knobs}
    base = [o for o in saved if key(o) not in given_knobs]
    try:
        run_dir = [unquote(a.split("=", 1)[1]) for a in argv if key(a) == "run_dir"][-1]
        changes = eval_setting_changes(Path(run_dir).expanduser(), base, _hydra_quoted(knobs),
                                       _hydra_quoted(settings))
    except UserError as exc:
        return str(exc)
    except Exception as exc:  # noqa: BLE001 - Hydra's composition errors: one line
        return one_line_error(exc)
    return changes, settings


def _task_render(cfg) -> None:
    from hetnet_uav.analysis.render import render_run

    out = render_run(cfg.run_dir, gif=os.environ.get("UAV_HIER_RENDER_GIF", "0") == "1",
                     progress=str(cfg.train.progress))
    for path in out.values():
        print(f"uav-hier render: wrote {_sh(Path(path).resolve())}", flush=True)


def _job_outcome(status: str, code: int) -> None:
    """A sweep job's outcome, for the sweep's end line and exit code (``SweepConsole``): one file per
    job under ``<sweep dir>/.job_outcomes/``, also for a job that wrote no ``job_status.json``."""
    from hydra.core.hydra_config import HydraConfig

    from hetnet_uav.experiment.checkpoint import write_json_atomic

    try:
        hc = HydraConfig.get()
        # a relative sweep dir is relative to where the sweep started (a job runs in its own directory)
        out = Path(str(hc.runtime.cwd)) / Path(str(hc.sweep.dir)).expanduser() / ".job_outcomes"
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / f"{int(hc.job.num)}.json", {"status": status, "exit_code": int(code),
                                                            "dir": os.getcwd()})
    except Exception as exc:  # noqa: BLE001 - the sweep's count is a convenience; the job's own files stay
        _err(f"uav-hier: could not record this sweep job's outcome: {exc}")


def _wrap_task(command: str, fn: Callable) -> Callable:
    """Validate, run, and turn failures into one line (a failed sweep job is marked, not fatal)."""

    def task(cfg) -> None:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        from hetnet_uav.config import validate_config

        from hetnet_uav.cli.console import job_summary, say

        import logging

        from hetnet_uav.experiment.checkpoint import ResumeRefused, RunDirBusy, RunDirTaken, sh

        logging.raiseExceptions = False  # a full disk must not print a logging traceback per message
        multirun = HydraConfig.get().mode == RunMode.MULTIRUN
        status_file = Path(os.getcwd()) / "job_status.json"
        t0 = time.perf_counter()
        summary = None
        previous = _install_sigterm()
        try:
            try:
                launcher = str(HydraConfig.get().runtime.choices.get("hydra/launcher", "local"))
                validate_config(cfg, check_hardware=not multirun or launcher in ("local", "basic"))
                say(f"uav-hier {command}: run dir {sh(Path(os.getcwd()).resolve())}")
                summary = fn(cfg)
            finally:
                if previous is not None:
                    import signal

                    signal.signal(signal.SIGTERM, previous)
        except KeyboardInterrupt as exc:
            term = isinstance(exc, Terminated)
            why = "terminated (SIGTERM)" if term else "interrupted"
            here = sh(os.getcwd())
            if command == "train":
                _err(f"uav-hier {command}: {why}; continue with: uav-hier train resume=true run_dir={here}")
                _write_status(status_file, {"status": "interrupted",
                                            "signal": "SIGTERM" if term else "SIGINT"})
            else:
                _err(f"uav-hier {command}: {why}; nothing of it was kept (a finished evaluation's files "
                     "stay); "
                     f"run it again with: uav-hier {command} run_dir={here}")
            code = EXIT_TERMINATED if term else EXIT_INTERRUPTED
            if multirun:
                _job_outcome("interrupted", code)
            raise SystemExit(code)
        except ModuleNotFoundError as exc:
            if not (exc.name or "").startswith("hetnet_uav"):
                code = _report(exc, command)
                if multirun:
                    _job_outcome("failed", code)
                    return
                raise SystemExit(code)
            _err(f"uav-hier {command}: not built yet (needs {exc.name})")
            if command == "train":
                _write_status(status_file, {"status": "failed", "error": f"needs {exc.name}"})
            if multirun:
                _job_outcome("failed", EXIT_NOT_BUILT)
                return
            raise SystemExit(EXIT_NOT_BUILT)
        except Exception as exc:  # noqa: BLE001 - the CLI boundary: one line, never a traceback
            code = _report(exc, command)
            # a busy or already-taken directory belongs to another run, and a refused resume left the
            # run as it was: their status is not this job's to write
            refused = isinstance(exc, (RunDirBusy, RunDirTaken, ResumeRefused))
            if command == "train" and not refused:
                _write_status(status_file, {"status": "failed",
                                            "error": str(exc).splitlines()[0] if str(exc) else type(exc).__name__})
            if not multirun:
                raise SystemExit(code)
            _job_outcome("refused" if refused else "failed", code)
            return
        code = 0
        status = {"status": "completed"}
        if command == "train":
            status, code = _final_status(summary)
            _write_status(status_file, status)
        if multirun:
            _job_outcome(str(status.get("status", "completed")), code)
        if command in ("train", "eval"):
            llm = bool(cfg.method.get("edge_llm", False) or cfg.method.get("haps_llm", False))
            out = summary.get("eval_csv") if isinstance(summary, dict) else None
            for line in job_summary(command, Path(os.getcwd()), time.perf_counter() - t0, llm,
                                    hints=not multirun, eval_csv=out):
                say(line)
        if command == "train" and isinstance(summary, dict) and summary.get("llm"):
            from hetnet_uav.experiment.runner import llm_summary_line

            _err(f"uav-hier train: {summary.get('status')}: LLM {llm_summary_line(summary['llm'], summary)}"
                 + (f"; above cognition.max_failure_fraction={summary.get('max_failure_fraction')}: exit "
                    f"{EXIT_DEGRADED}" if code else ""))
        if code and not multirun:
            raise SystemExit(code)

    return task


def _run_hydra(command: str, argv: List[str], fn: Callable, extra: List[str] | None = None) -> int:
    import hydra

    from hetnet_uav.cli.precheck import precheck
    from hetnet_uav.config import conf_dir, register_configs

    extra = list(extra or [])
    problem = _output_problem(command, argv, extra)
    # paths (run_dir, hydra.run.dir, ...) go to Hydra quoted: spaces, non-ASCII, ',' or '=' in them
    argv, extra = _hydra_quoted(argv), _hydra_quoted(extra)
    problem = precheck(argv, extra) or problem
    if problem:
        _err(f"uav-hier {command}: {problem}")
        return EXIT_USER_ERROR
    register_configs()
    from hetnet_uav.cli import console

    console.SWEEP_EXIT = None
    # argv[0] is what Hydra's shell-completion script registers: the program, not "uav-hier train".
    sys.argv = ["uav-hier", *argv, *extra]
    app = hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")(_wrap_task(command, fn))
    try:
        app()
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 1
    except Exception as exc:  # noqa: BLE001 - Hydra's own argument errors, e.g. -m with --cfg
        return _report(exc, command)
    return int(console.SWEEP_EXIT or 0)  # a sweep: non-zero when a job failed, was refused or degraded


#: Overrides whose value is a file-system path (quoted for Hydra's grammar on the way in).
PATH_KEYS = ("run_dir", "hydra.run.dir", "hydra.sweep.dir")


def unquote(value: str) -> str:
    """A value with the quotes a user gave for Hydra's grammar (``'/a b'``, ``"/a b"``) removed."""
    if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
        q = value[0]
        return value[1:-1].replace("\\" + q, q)
    return value


def hydra_quote(value: str) -> str:
    """``value`` as a single-quoted string of Hydra's override grammar (any character, taken literally
    but for ``${...}`` interpolations)."""
    import re

    body = re.sub(r"(\\*)'", lambda m: m.group(1) * 2 + "\\'", value)
    body = re.sub(r"(\\+)$", lambda m: m.group(1) * 2, body)  # a backslash before the closing quote
    return f"'{body}'"


def _path_arg(arg: str) -> tuple[str, str] | None:
    """``(key, raw path)`` of a path override (its quotes removed), else None."""
    if "=" not in arg or arg.startswith("-"):
        return None
    key, value = arg.split("=", 1)
    return (key, unquote(value)) if key.lstrip("+~") in PATH_KEYS else None


def _unquoted(argv: List[str]) -> List[str]:
    out = []
    for a in argv:
        kv = _path_arg(a)
        out.append(f"{kv[0]}={kv[1]}" if kv else a)
    return out


def _hydra_quoted(argv: List[str]) -> List[str]:
    out = []
    for a in argv:
        kv = _path_arg(a)
        out.append(f"{kv[0]}={hydra_quote(kv[1])}" if kv else a)
    return out


def _nearest_existing(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _output_problem(command: str, argv: List[str], extra: List[str]) -> str | None:
    """One line when the job's output directory cannot be written (before Hydra tries and fails
    with a traceback), or when a fresh training run would overwrite a run (.hydra included)."""
    if any(a in ("--help", "-h", "--hydra-help", "--info", "-i", "--cfg", "-c", "-sc", "--shell-completion")
           or a.startswith(("--cfg", "--info", "-sc", "--shell-completion")) for a in argv):
        return None
    args = [*argv, *extra]

    def value(key: str) -> str | None:
        vals = [unquote(a.split("=", 1)[1]) for a in args if a.split("=", 1)[0].lstrip("+~") == key]
        return vals[-1] if vals else None

    multirun = any(a in ("-m", "--multirun") for a in argv)
    run_dir = value("run_dir")
    if command in ("eval", "render") or run_dir:
        target = Path(run_dir or ".")
    elif multirun:
        target = Path(value("hydra.sweep.dir") or "multirun")
    else:
        target = Path(value("hydra.run.dir") or "outputs")
    base = _nearest_existing(target)
    if not base.is_dir():  # Hydra's makedirs would print a FileExistsError traceback
        key = "run_dir" if (command in ("eval", "render") or run_dir) else \
            ("hydra.sweep.dir" if multirun else "hydra.run.dir")
        return (f"{key}={target} is not a directory: {base} is an existing file; "
                "choose a directory path (an existing run directory or a new one)")
    if not os.access(base, os.W_OK):
        import errno

        why = os.strerror(errno.EROFS) if _read_only_fs(base) else "permission denied"
        return f"output directory {target.absolute()} is not writable ({base}: {why})"
    if command == "train" and not multirun and not run_dir and value("hydra.run.dir"):
        d = Path(value("hydra.run.dir"))
        truthy = ("true", "True", "1", "yes")
        if (value("overwrite") not in truthy and value("resume") not in truthy
                and any((d / n).exists() for n in ("checkpoint.json", "episodes.csv", "model.zip"))):
            from hetnet_uav.experiment.checkpoint import sh

            return (f"{d.absolute()} already holds a run; continue it with: uav-hier train resume=true "
                    f"run_dir={sh(d.absolute())}, or replace it with overwrite=true")
    return None


def _read_only_fs(path: Path) -> bool:
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def _run_dir_overrides(command: str, argv: List[str]) -> List[str] | None:
    """eval / render act on an existing run: load its config, write into it."""
    if any(a in ("--help", "-h", "--hydra-help") for a in argv):
        return [f"hydra/help={command}"]
    run_dirs = [a.split("=", 1)[1] for a in argv if a.startswith("run_dir=")]
    if not run_dirs:
        _err(f"uav-hier {command}: run_dir=DIR is required (a run directory written by 'uav-hier train')")
        return None
    run_dir = Path(run_dirs[-1]).expanduser().resolve()
    if not (run_dir / ".hydra" / "config.yaml").is_file():
        _err(f"uav-hier {command}: run_dir={run_dir} is not a run directory (no .hydra/config.yaml)")
        return None
    return [f"hydra.run.dir={run_dir}", "hydra.output_subdir=null", f"hydra.job.name={command}"]


def _cmd_hydra(command: str, argv: List[str]) -> int:
    argv = _unquoted(argv)  # from here on, path values are raw paths; _run_hydra quotes them for Hydra
    if command == "train":
        if not any(a.startswith("run_dir=") for a in argv):
            return _run_hydra("train", argv, _task_train)
        # resume=true run_dir=DIR: continue that run in place, with the run's own overrides.
        if not any(a in ("resume=true", "resume=True") for a in argv):
            _err("uav-hier train: run_dir=DIR goes with resume=true (continue the run in DIR)")
            return EXIT_USER_ERROR
        extra = _run_dir_overrides("train", argv)
        if extra is None:
            return EXIT_USER_ERROR
        # keep the run's .hydra/ as it was written at the start (no rewritten overrides.yaml on resume)
        extra = [e for e in extra if not e.startswith("hydra.job.name")]
        argv = [f"run_dir={Path(a.split('=', 1)[1]).expanduser().resolve()}" if a.startswith("run_dir=") else a for a in argv]
        return _run_hydra("train", _saved_overrides(argv) + argv, _task_train, extra)
    if command == "render":  # gif=true is the render command's own flag, not a config key
        gif = [a for a in argv if a.split("=", 1)[0] == "gif"]
        argv = [a for a in argv if a.split("=", 1)[0] != "gif"]
        os.environ["UAV_HIER_RENDER_GIF"] = "1" if gif and gif[-1].split("=", 1)[-1].lower() in ("true", "1", "yes") else "0"
    extra = _run_dir_overrides(command, argv)
    if extra is None:
        return EXIT_USER_ERROR
    # Hydra changes into the run directory, so a relative run_dir must be made absolute first.
    argv = [f"run_dir={Path(a.split('=', 1)[1]).expanduser().resolve()}" if a.startswith("run_dir=") else a for a in argv]
    task = _task_render
    if command == "eval":  # overrides of the setting: applied (and recorded) or refused, never ignored
        found = _eval_setting(argv)
        if isinstance(found, str):
            _err(f"uav-hier eval: {found}")
            return EXIT_USER_ERROR
        task = functools.partial(_task_eval, setting=found[0], setting_overrides=found[1])
    # The saved run's own overrides come first so that eval sees the trained scenario.
    argv = _saved_overrides(argv) + [a for a in argv]
    return _run_hydra(command, argv, task, extra)


def _saved_overrides(argv: List[str], keep_given: bool = False) -> List[str]:
    run_dirs = [a.split("=", 1)[1] for a in argv if a.startswith("run_dir=")]
    if not run_dirs:
        return []
    path = Path(run_dirs[-1]).expanduser() / ".hydra" / "overrides.yaml"
    if not path.is_file():
        return []
    from omegaconf import OmegaConf

    saved = [str(o) for o in OmegaConf.load(path)]
    given = set() if keep_given else {a.split("=", 1)[0].lstrip("+~") for a in argv if "=" in a}
    return [o for o in saved if o.split("=", 1)[0].lstrip("+~") not in given and not o.startswith(("resume=", "run_dir="))]


# --------------------------------------------------------------------------- figures / bench
def _cmd_figures(argv: List[str]) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="uav-hier figures", description=COMMANDS["figures"])
    parser.add_argument("dirs", nargs="+", help="run or multirun directories")
    parser.add_argument("--out", default=None, help="output directory (default: <first dir>/figures)")
    parser.add_argument("--smoothing", type=int, default=None, help="moving-average window for training curves [UAV-episodes]")
    parser.add_argument("--m-scale", choices=("auto", "linear", "log"), default="auto",
                        help="Fig. 3d's M axis: auto = log when M spans more than a decade (fig3d_large)")
    parser.add_argument("--ho-scale", choices=("auto", "linear", "log"), default="auto",
                        help="Fig. 3d's handover-probability axis: auto = log when the means span more than "
                             "two decades (the random reference's 0.8 beside ~0.005)")
    # run_dir=DIR, as every other command takes a run, is accepted too.
    argv = [a.split("=", 1)[1] if a.startswith(("run_dir=", "dir=")) else a for a in argv]
    args = parser.parse_args(argv)
    try:
        from hetnet_uav.analysis.figures import make_figures
    except ModuleNotFoundError as exc:
        _err(f"uav-hier figures: not built yet (needs {exc.name})")
        return EXIT_NOT_BUILT
    kwargs = {"smoothing_window": args.smoothing} if args.smoothing else {}
    kwargs["m_scale"] = args.m_scale
    kwargs["ho_scale"] = args.ho_scale
    from hetnet_uav.experiment.progress import Heartbeat

    t0 = time.perf_counter()
    try:
        with Heartbeat("figures"):
            out = make_figures(args.dirs, args.out, **kwargs)
    except OSError as exc:
        from hetnet_uav.experiment.checkpoint import STORAGE_ERRNOS

        if exc.errno not in STORAGE_ERRNOS:
            return _report(exc, "figures")
        if _debug():
            traceback.print_exc()
        target = Path(args.out) if args.out else Path(args.dirs[0]) / "figures"
        _err(f"uav-hier figures: cannot write the figures into {target.absolute()}: {exc.strerror or exc} "
             f"({exc.filename or target}); give a writable directory with --out DIR")
        return EXIT_USER_ERROR
    except Exception as exc:  # noqa: BLE001
        return _report(exc, "figures")
    if isinstance(out, dict):
        for name, path in out.items():
            print(f"uav-hier figures: wrote {_sh(Path(path).resolve())}")
        if out:
            where = _sh(Path(next(iter(out.values()))).resolve().parent)
            print(f"uav-hier figures: {len(out)} files in {where} "
                  f"({time.perf_counter() - t0:.0f} s)")
    else:
        print(out)
    return 0


BENCH_MODULES = {
    "sim": "hetnet_uav.sim.bench",
    "radio": "hetnet_uav.radio.bench",
    "env": "hetnet_uav.env.bench",
    "train": "hetnet_uav.learn.bench",
    "llm": "hetnet_uav.cognition.bench",
    "references": "hetnet_uav.learn.reference_bench",
    "learn": "hetnet_uav.experiment.bench_learn",
}


def _cmd_bench(argv: List[str]) -> int:
    import argparse
    import importlib
    import inspect

    parser = argparse.ArgumentParser(prog="uav-hier bench", description="Benchmarks; figures are printed, never asserted.")
    parser.add_argument("layer", choices=sorted(BENCH_MODULES), help="what to measure")
    parser.add_argument("--json", action="store_true", help="print the records as a JSON list on the last line")
    parser.add_argument("--num-uavs", type=int, nargs="+", default=None, help="UAV counts M (default per benchmark)")
    parser.add_argument("--backends", nargs="+", default=None, help="physics backends (sim)")
    parser.add_argument("--quick", action="store_true", help="shorter measurement")
    parser.add_argument("--methods", nargs="+", default=None, help="learn: methods to train (ddqn, hier_llm, envelope, ...)")
    parser.add_argument("--profile", default=None, help="learn: training budget profile (smoke, quick, paper)")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="learn: training seeds")
    parser.add_argument("--out", default=None, help="learn: keep the run directories here (default: a temporary one)")
    parser.add_argument("--scenarios", nargs="+", default=None, help="references, env, sim: scenario options (default, sparse)")
    parser.add_argument("--device", default=None, help="train: torch device of the learner (cpu, cuda, cuda:1)")
    args = parser.parse_args(argv)
    try:
        module = importlib.import_module(BENCH_MODULES[args.layer])
    except ModuleNotFoundError as exc:
        _err(f"uav-hier bench {args.layer}: not built yet (needs {exc.name})")
        return EXIT_NOT_BUILT
    params = inspect.signature(module.run).parameters
    kwargs = {}
    if args.num_uavs is not None and "num_uavs" in params:
        default = params["num_uavs"].default
        kwargs["num_uavs"] = args.num_uavs[0] if isinstance(default, int) and len(args.num_uavs) == 1 else tuple(args.num_uavs)
    if args.backends is not None and "backends" in params:
        kwargs["backends"] = tuple(args.backends)
    if args.quick and "quick" in params:
        kwargs["quick"] = True
    for name in ("methods", "profile", "seeds", "out", "scenarios", "device"):
        value = getattr(args, name)
        if value is not None and name in params:
            kwargs[name] = tuple(value) if isinstance(value, list) else value
    from hetnet_uav.experiment.progress import Heartbeat

    try:
        with Heartbeat(f"bench {args.layer}") as beat:
            records = module.run(**kwargs)
    except Exception as exc:  # noqa: BLE001
        return _report(exc, f"bench {args.layer}")
    from hetnet_uav.bench_targets import annotate

    _print_records(annotate(records))
    _err(f"uav-hier bench {args.layer}: {len(records)} records in {beat.elapsed_s():.0f} s (nothing written to disk"
         f"{'; --json: the last stdout line' if args.json else ''})")
    if args.json:
        print(json.dumps(records))
    return 0


def _print_records(records: list[dict]) -> None:
    try:
        from rich.console import Console
        from rich.table import Table

        table = Table(title="uav-hier bench")
        with_target = any("target" in r for r in records)
        for col in ("bench", "backend", "num_uavs", "value", "unit") + (("target",) if with_target else ()):
            table.add_column(col, justify="right" if col in ("num_uavs", "value") else "left")
        for r in records:
            v = r.get("value")
            row = [str(r.get("bench")), str(r.get("backend")), str(r.get("num_uavs")),
                   (f"{v:.3g}" if abs(v) < 10 else f"{v:,.1f}") if isinstance(v, (int, float)) else str(v),
                   str(r.get("unit"))]
            table.add_row(*row, *((str(r.get("target", "")),) if with_target else ()))
        Console(stderr=False, width=max(110, max((len(str(r.get("bench"))) for r in records), default=0) + 70
                                        + (40 if with_target else 0))).print(table)
    except ImportError:  # pragma: no cover
        for r in records:
            print(r)


# --------------------------------------------------------------------------- shell completion
def _complete(rest: List[str]) -> int:
    """Answer the query of Hydra's completion script (``uav-hier -sc query=bash``).

    The script sends the whole line (``COMP_LINE``); the command word is completed here and
    the rest is handed to that command's Hydra app with the command word removed, so Hydra
    completes config groups and keys as for any Hydra app. Install it with
    ``eval "$(uav-hier train -sc install=bash)"``.
    """
    line = os.environ.get("COMP_LINE", "")
    point = int(os.environ.get("COMP_POINT", len(line)))
    words = line[:point].split()
    completing_command = len(words) <= 1 or (len(words) == 2 and not line[:point].endswith(" "))
    if completing_command:
        prefix = words[1] if len(words) == 2 else ""
        print(" ".join(c for c in COMMANDS if c.startswith(prefix)))
        return 0
    command = words[1]
    if command == "bench":
        print(" ".join(sorted(BENCH_MODULES)) + " --json --num-uavs --backends --quick")
        return 0
    if command not in ("train", "eval", "render"):
        return 0
    start = line.index(command, len(words[0]))
    os.environ["COMP_LINE"] = line[:start] + line[start + len(command) + 1:]
    os.environ["COMP_POINT"] = str(max(0, point - len(command) - 1))
    return _run_hydra(command, ["--shell-completion", *(rest or ["query=bash"])], _task_train)


# --------------------------------------------------------------------------- entry point
def main(argv: List[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0 if argv else EXIT_USER_ERROR
    if argv[0] in ("--version", "-V"):
        print(f"uav-hier {__version__}")
        return 0
    command, rest = argv[0], argv[1:]
    if command in ("-sc", "--shell-completion"):
        return _complete(rest)
    if command not in COMMANDS:
        _err(f"uav-hier: unknown command '{command}'; allowed: {', '.join(COMMANDS)}")
        return EXIT_USER_ERROR
    if command in ("train", "eval", "render"):
        return _cmd_hydra(command, rest)
    if command == "figures":
        return _cmd_figures(rest)
    if command == "reproduce":  # plain argparse (cli/reproduce.py)
        from hetnet_uav.cli.reproduce import main as reproduce

        return reproduce(rest)
    return _cmd_bench(rest)


if __name__ == "__main__":
    sys.exit(main())
