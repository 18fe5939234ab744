"""Reliability, second pass (issue 34, items 1-5, 10, 11, 13): kills and signals at the command line,
sweeps that fail loudly, refused resumes that leave a run alone, advice that works when pasted.

Kills and signals run the CLI as a subprocess (``python -m hetnet_uav``), wait for a file that marks
the moment, send the signal, then resume and assert on the files and exit codes. The rest runs
in-process through ``main([...])``; a printed command is "pasted" with ``shlex.split`` (the POSIX
shell's word splitting), and once through a real ``bash -c``.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from hetnet_uav.cli.main import EXIT_DEGRADED, EXIT_SWEEP_FAILED, EXIT_TERMINATED, EXIT_USER_ERROR, main

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ["train=smoke", "scenario.num_uavs=5", "scenario.t_max_s=4", "train.progress=none",
         "train.tensorboard=false", "train.total_uav_steps=600", "train.checkpoint_every_uav_steps=300",
         "train.eval_seeds=[7]", "train.eval_duration_s=2", "learner.net_arch=[16]", "learner.batch_size=16",
         "learner.learning_starts=100", "learner.buffer_size=2000"]


def _one_line(err: str, *needles: str) -> str:
    assert "Traceback" not in err, err
    hit = [ln for ln in err.splitlines() if all(n in ln for n in needles)]
    assert hit, err
    return hit[-1]


def _spawn(args: list[str], cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "hetnet_uav", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(proc: subprocess.Popen, test) -> None:
    """Poll until ``test()`` holds (the marker); fail with the job's output if it ends first."""
    while not test():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the job ended (exit {proc.returncode}) before the marker:\n{out}\n{err}")
        time.sleep(0.02)


def _eval_started(run: Path):
    # today's evaluation writes eval.csv.partial; before the fix it wrote eval.csv (header first)
    return lambda: (run / "eval.csv.partial").is_file() or (run / "eval.csv").is_file()


LONG_EVAL = [a for a in SMOKE if not a.startswith(("train.eval_seeds", "train.eval_duration_s"))] + [
    "train.eval_seeds=[7,8,9]", "train.eval_duration_s=60", "scenario.t_max_s=20"]


# ----------------------------------------------------------------------------- item 1 (and 5 in evaluation)
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_an_interrupted_evaluation_is_redone_by_resume(tmp_path, sig):
    run = tmp_path / "run"
    proc = _spawn(["train", *LONG_EVAL, f"hydra.run.dir={run}"], tmp_path)
    _wait_for(proc, _eval_started(run))
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err, err
    if sig == signal.SIGTERM:
        assert proc.returncode == EXIT_TERMINATED, err
    if sig != signal.SIGKILL:
        assert json.loads((run / "job_status.json").read_text())["status"] == "interrupted"
        _one_line(err, "uav-hier train resume=true run_dir=")
    assert not (run / "eval.csv").is_file() or len(pd.read_csv(run / "eval.csv")) == 0
    code = main(["train", "resume=true", f"run_dir={run}"])
    assert code == 0
    ev = pd.read_csv(run / "eval.csv")
    assert sorted(set(ev.seed)) == [7, 8, 9] and list(ev.episode) == list(range(len(ev)))
    assert json.loads((run / "job_status.json").read_text())["status"] == "completed"
    assert not (run / "eval.csv.partial").exists()


# ----------------------------------------------------------------------------- item 5: SIGTERM in training
def test_sigterm_in_training_writes_a_checkpoint_and_a_status(tmp_path):
    run = tmp_path / "run"
    args = [a for a in SMOKE if not a.startswith(("train.total_uav_steps", "train.checkpoint_every"))]
    proc = _spawn(["train", *args, "train.total_uav_steps=200000", "train.checkpoint_every_uav_steps=500",
                   f"hydra.run.dir={run}"], tmp_path)
    _wait_for(proc, lambda: (run / "checkpoint.json").is_file())
    first = json.loads((run / "checkpoint.json").read_text())["uav_steps"]
    time.sleep(0.3)  # some training past the periodic checkpoint
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_TERMINATED, err
    line = _one_line(err, "terminated (SIGTERM)", "resume=true")
    assert json.loads((run / "job_status.json").read_text()) == {"status": "interrupted", "signal": "SIGTERM"}
    meta = json.loads((run / "checkpoint.json").read_text())
    assert not meta["complete"] and meta["uav_steps"] >= first  # the interrupt's own checkpoint (or a later one)
    assert meta["dir"] == max((p for p in (run / "checkpoints").iterdir() if p.name.startswith("ckpt_")),
                              key=lambda p: p.stat().st_mtime).relative_to(run).as_posix()
    from hetnet_uav.experiment.checkpoint import Checkpointer

    assert Checkpointer(run).load_state().uav_steps == meta["uav_steps"]
    assert shlex.split(line.split("continue with: ", 1)[1])[-1] == f"run_dir={run}"


# ----------------------------------------------------------------------------- item 2: a refused resume
def test_a_refused_resume_leaves_the_runs_status(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", *SMOKE, f"hydra.run.dir={run}"]) == 0
    status = (run / "job_status.json").read_text()
    assert json.loads(status)["status"] == "completed"
    capsys.readouterr()
    assert main(["train", "resume=true", f"run_dir={run}", "learner.learning_rate=0.001"]) == EXIT_USER_ERROR
    _one_line(capsys.readouterr().err, "cannot change the run's config", "learner.learning_rate")
    assert (run / "job_status.json").read_text() == status
    from hetnet_uav.analysis.loading import load_runs

    assert not load_runs(run).problems()  # figures still takes the run


# ----------------------------------------------------------------------------- item 4: sweeps fail loudly
#: in-process jobs (Hydra's basic launcher), so that a monkeypatched runner is the one they call
BASIC = ["hydra/launcher=basic", "hydra.sweep.subdir=${hydra.job.num}"]

def test_a_sweep_exits_non_zero_when_a_job_fails_or_is_refused(tmp_path, capsys, monkeypatch):
    from hetnet_uav.experiment import runner

    real = runner.run_experiment

    def flaky(cfg, run_dir):
        if int(cfg.seed) == 1:
            raise RuntimeError("the node ran out of memory")
        return real(cfg, run_dir)

    monkeypatch.setattr(runner, "run_experiment", flaky)
    sweep = tmp_path / "sweep"
    assert main(["train", "-m", *SMOKE, *BASIC, "seed=0,1", f"hydra.sweep.dir={sweep}"]) == EXIT_SWEEP_FAILED
    out = capsys.readouterr().out
    _one_line(out, "sweep done", "1 completed, 1 failed", f"exit {EXIT_SWEEP_FAILED}")
    monkeypatch.setattr(runner, "run_experiment", real)
    # the same sweep again: job 0's directory holds a run (refused, not "completed"); job 1 runs now
    assert main(["train", "-m", *SMOKE, *BASIC, "seed=0,1", f"hydra.sweep.dir={sweep}"]) == EXIT_SWEEP_FAILED
    out = capsys.readouterr().out
    _one_line(out, "sweep done", "1 completed, 1 refused")
    _one_line(out, "refused: ", str(sweep / "0"))
    assert json.loads((sweep / "0" / "job_status.json").read_text())["status"] == "completed"


def test_a_joblib_sweep_into_a_used_directory_exits_5(tmp_path):
    """The default launcher runs jobs in other processes: their outcomes still reach the sweep's end."""
    sweep = tmp_path / "sweep"
    args = ["train", "-m", *SMOKE, "seed=0", "hydra.sweep.subdir=${hydra.job.num}", f"hydra.sweep.dir={sweep}"]
    first = subprocess.run([sys.executable, "-m", "hetnet_uav", *args], cwd=tmp_path, capture_output=True,
                           text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)), check=False)
    assert first.returncode == 0, first.stderr
    _one_line(first.stdout, "sweep done", "1 completed")
    again = subprocess.run([sys.executable, "-m", "hetnet_uav", *args], cwd=tmp_path, capture_output=True,
                           text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)), check=False)
    assert again.returncode == EXIT_SWEEP_FAILED, again.stdout + again.stderr
    _one_line(again.stdout, "sweep done", "1 refused", f"exit {EXIT_SWEEP_FAILED}")


def test_a_sweep_with_degraded_jobs_says_so_and_exits_4(tmp_path, capsys, monkeypatch):
    from hetnet_uav.experiment import runner

    def degraded(cfg, run_dir):  # one LLM call of ten failed: completed_degraded within the fraction
        llm = {"edge": {"calls": 10, "failures": 1, "skipped": 0, "degraded": 0, "recovered": 0,
                        "state": "closed"}}
        return {"uav_steps": 1, "episodes": 0, "eval_episodes": 0, "llm": llm, **runner.llm_health(llm, 0.5)}

    monkeypatch.setattr(runner, "run_experiment", degraded)
    sweep = tmp_path / "sweep"
    assert main(["train", "-m", *SMOKE, *BASIC, "seed=0,1", f"hydra.sweep.dir={sweep}"]) == EXIT_DEGRADED
    _one_line(capsys.readouterr().out, "sweep done", "2 completed_degraded", f"exit {EXIT_DEGRADED}")


# ----------------------------------------------------------------------------- item 10
def test_run_dir_on_an_existing_file_is_one_line(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    for argv in (["train", *SMOKE, f"hydra.run.dir={f}"], ["train", *SMOKE, f"hydra.run.dir={f}/sub"],
                 ["train", "-m", *SMOKE, "seed=0,1", f"hydra.sweep.dir={f}"]):
        assert main(argv) == EXIT_USER_ERROR
        _one_line(capsys.readouterr().err, "is not a directory", str(f))
    assert f.read_text() == "x"


# ----------------------------------------------------------------------------- item 11
def test_a_run_directory_with_spaces_and_non_ascii_characters(tmp_path, capsys):
    run = tmp_path / "runs dir" / "flüge, M=5"
    # as a shell passes `hydra.run.dir="<path>"`: one argument holding spaces, ',', '=' and 'ü'
    assert main(["train", *SMOKE, f"hydra.run.dir={run}"]) == 0
    out = capsys.readouterr().out
    nxt = [ln for ln in out.splitlines() if ln.strip().startswith("next:")][-1].split("next:", 1)[1]
    figures, render = (shlex.split(part) for part in nxt.strip().split("   "))
    assert figures[:2] == ["uav-hier", "figures"] and Path(figures[2]) == run.resolve()
    assert render[2] == f"run_dir={run.resolve()}"
    assert main(["eval", *render[2:3]]) == 0  # the pasted run_dir= for eval
    assert len(pd.read_csv(run / "eval.csv")) > 0
    assert main(["train", "resume=true", *render[2:3], "train.total_uav_steps=900"]) == 0
    assert json.loads((run / "checkpoint.json").read_text())["uav_steps"] >= 900
    # quotes given for Hydra's grammar are not kept as part of the path
    assert main(["eval", f"run_dir='{run}'"]) == 0
    assert main(["eval", f'run_dir="{run}"']) == 0
    capsys.readouterr()
    # and once through a real shell: the printed resume hint of a finished run's refusal
    assert main(["train", *SMOKE, f"hydra.run.dir={run}"]) == EXIT_USER_ERROR
    hint = _one_line(capsys.readouterr().err, "continue it with: ")
    cmd = hint.split("continue it with: ", 1)[1].split(", or replace", 1)[0]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = cmd.replace("uav-hier", f"{shlex.quote(sys.executable)} -m hetnet_uav", 1)
    done = subprocess.run(["bash", "-c", cmd + " train.total_uav_steps=1200"], env=env, capture_output=True,
                          text=True, cwd=tmp_path, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads((run / "checkpoint.json").read_text())["uav_steps"] >= 1200


# ----------------------------------------------------------------------------- item 13: advice that works
class Killed(BaseException):
    """Stands for kill -9 (nothing of the CLI's clean-up handles it)."""


def test_resume_advice_after_a_kill_before_the_first_checkpoint_works(tmp_path, capsys, monkeypatch):
    from hetnet_uav.env.vec import SwarmVecEnv

    run = tmp_path / "run"
    original = SwarmVecEnv.step_wait
    calls = {"n": 0}

    def killed(self):
        calls["n"] += 1
        if calls["n"] == 30:  # 150 UAV steps: before the first checkpoint at 300
            raise Killed
        return original(self)

    monkeypatch.setattr(SwarmVecEnv, "step_wait", killed)
    with pytest.raises(Killed):
        main(["train", *SMOKE, f"hydra.run.dir={run}"])
    monkeypatch.setattr(SwarmVecEnv, "step_wait", original)
    assert (run / "episodes.csv").is_file() and not (run / "checkpoint.json").exists()
    capsys.readouterr()
    assert main(["train", "resume=true", f"run_dir={run}"]) == EXIT_USER_ERROR
    line = _one_line(capsys.readouterr().err, "holds no checkpoint", "start it again with: ")
    words = shlex.split(line.split("start it again with: ", 1)[1])
    assert words[:2] == ["uav-hier", "train"] and "overwrite=true" in words
    assert main(words[1:]) == 0  # the advice, pasted, works
    assert json.loads((run / "job_status.json").read_text())["status"] == "completed"


def test_a_lost_checkpoint_json_gets_the_copy_command(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", *SMOKE, f"hydra.run.dir={run}"]) == 0
    (run / "checkpoint.json").unlink()
    capsys.readouterr()
    assert main(["train", "resume=true", f"run_dir={run}", "train.total_uav_steps=900"]) == EXIT_USER_ERROR
    line = _one_line(capsys.readouterr().err, "checkpoint.json is missing", "cp ")
    cp = shlex.split(line.split("cp ", 1)[1].split(", then", 1)[0])
    assert Path(cp[0]).name == "state.json" and Path(cp[1]) == run / "checkpoint.json"
    subprocess.run(["cp", *cp], check=True)
    assert main(["train", "resume=true", f"run_dir={run}", "train.total_uav_steps=900"]) == 0


def test_figures_on_a_read_only_run_directory_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    import errno

    from hetnet_uav.analysis import figures

    run = tmp_path / "run"
    assert main(["train", *SMOKE, f"hydra.run.dir={run}"]) == 0
    capsys.readouterr()

    def read_only(*args, **kwargs):  # what a read-only mount answers to mkdir/open (real mounts: below)
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(run / "figures"))

    monkeypatch.setattr(figures, "make_figures", read_only)
    assert main(["figures", str(run)]) == EXIT_USER_ERROR
    _one_line(capsys.readouterr().err, "uav-hier figures: cannot write the figures into", "Read-only",
              "--out")
