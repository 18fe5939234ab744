"""Reliability at the command line (issue 12): validation holes, read-only and full output
directories, a busy run directory, a degraded LLM run — one line, no traceback, a known exit code.

The CLI runs in-process (``main([...])``), so faults can be injected by monkeypatching.
Read-only directories are real read-only tmpfs mounts (root in the dev/CI container); the
tests that need them skip, with the reason, where mounting is not allowed.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
from pathlib import Path

import pytest

from hetnet_uav.cli.main import EXIT_DEGRADED, EXIT_USER_ERROR, main
from hetnet_uav.config import ConfigError, compose

SMOKE = ["train=smoke", "scenario.num_uavs=3", "scenario.t_max_s=2.0", "train.progress=none",
         "train.tensorboard=false", "train.total_uav_steps=600", "train.checkpoint_every_uav_steps=300",
         "train.eval_seeds=[7]", "train.eval_duration_s=2", "learner.net_arch=[16]", "learner.batch_size=16",
         "learner.learning_starts=100", "learner.buffer_size=2000"]


def _one_line_error(err: str, *needles: str) -> None:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    hit = [ln for ln in lines if all(n in ln for n in needles)]
    assert hit, err


# ----------------------------------------------------------------------------- validation holes
HOLES = [
    ("scenario.airspace_size_m=[1000,1000,inf]", "scenario.airspace_size_m", "finite"),
    ("learner.net_arch=[]", "learner.net_arch", "at least 1 element"),
    ("learner.net_arch=[0]", "learner.net_arch", ">= 1"),
    ("learner.buffer_size=1", "learner.buffer_size", ">= max(learner.batch_size"),
    ("train.eval_seeds=[]", "train.eval_seeds", "at least 1 element"),
    ("train.steps_csv_every_s=inf", "train.steps_csv_every_s", "finite"),
    ("cognition.t_llm_s=1.03", "cognition.t_llm_s", "whole number of control steps"),
    ("cognition.t_haps_s=5.01", "cognition.t_haps_s", "whole number of control steps"),
    ("cognition.t_llm_s=inf", "cognition.t_llm_s", "finite"),
    ("scenario.t_max_s=inf", "scenario.t_max_s", "finite"),
    ("env.reward.alpha=[0,0,0]", "env.reward.alpha", "positive sum"),
    ("scenario.d_safe_m=1e9", "scenario.d_safe_m", "lateral airspace"),
    # issue 34, items 9 and 12
    ("cognition.memory_k=0", "cognition.memory_k", ">= 1 and <= 100"),
    ("train.eval_seeds=[1000,1001,1000]", "train.eval_seeds", "distinct seeds (repeated: [1000]"),
    ("radio.haps.altitude_m=10", "radio.haps.altitude_m", ">= 1000 m"),
    ("radio.haps.altitude_m=999", "radio.haps.altitude_m", ">= 1000 m"),
    ("radio.haps.bandwidth_hz=0", "radio.haps.bandwidth_hz", "> 0.0"),
    ("radio.haps.quota=-1", "radio.haps.quota", ">= 1"),
    ("radio.tbs.quota=0", "radio.tbs.quota", ">= 1"),
]


def test_the_paper_haps_altitude_and_the_minimum_are_accepted():
    assert compose(["radio.haps.altitude_m=1000"]).radio.haps.altitude_m == 1000.0
    assert compose([]).radio.haps.altitude_m == 20000.0
    # above the airspace: a 2 km high one needs a HAPS above 2 km
    with pytest.raises(ConfigError, match=r"radio.haps.altitude_m=1500.0 .*>= 2000 m"):
        compose(["scenario.airspace_size_m=[1000,1000,2000]", "radio.haps.altitude_m=1500"])


def test_a_sweep_with_memory_k_0_stops_before_any_job(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["train", "-m", "method=hier_llm", "cognition.memory_k=5,0", *SMOKE]) == EXIT_USER_ERROR
    _one_line_error(capsys.readouterr().err, "cognition.memory_k=0", ">= 1")
    assert not (tmp_path / "multirun").exists()


@pytest.mark.parametrize("override, key, allowed", HOLES)
def test_validation_holes_are_one_line_config_errors(override, key, allowed):
    with pytest.raises(ConfigError) as err:
        compose([override])
    msg = str(err.value)
    assert msg.startswith(f"config error: {key}=") and allowed in msg and "\n" not in msg


def test_cuda_without_cuda_is_an_error_not_a_cpu_run():
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA: train.device=cuda is valid here")
    with pytest.raises(ConfigError, match=r"train.device='cuda' is not allowed; allowed: 'cpu' or 'auto' \(no CUDA"):
        compose(["train.device=cuda"])
    with pytest.raises(ConfigError, match="train.device"):
        compose(["train.device=gpu0"])
    compose(["train.device=cuda"], check_hardware=False)  # a sweep sent to a cluster checks it on the node


def test_a_runtime_hole_stops_the_cli_before_anything_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["train", "cognition.t_llm_s=1.03"]) == EXIT_USER_ERROR
    _one_line_error(capsys.readouterr().err, "cognition.t_llm_s=1.03", "whole number")
    assert not (tmp_path / "outputs").exists()


# ----------------------------------------------------------------------------- read-only directories
@pytest.fixture
def mount_point(tmp_path):
    """A tmpfs mount at tmp_path/mnt; yields (path, remount(ro: bool))."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    try:
        subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(mnt)], check=True,
                       capture_output=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        pytest.skip(f"cannot mount a tmpfs here ({exc}); read-only/full directories need it")

    def remount(ro: bool) -> None:
        subprocess.run(["mount", "-o", f"remount,{'ro' if ro else 'rw'}", str(mnt)], check=True, capture_output=True)

    yield mnt, remount
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_read_only_output_directory_is_one_line_for_every_command(mount_point, capsys, monkeypatch):
    mnt, remount = mount_point
    from omegaconf import OmegaConf

    from hetnet_uav.experiment.runner import run_experiment

    run = mnt / "run"
    cfg = compose(SMOKE)
    run_experiment(cfg, run)
    (run / ".hydra").mkdir()
    OmegaConf.save(cfg, run / ".hydra" / "config.yaml")
    remount(True)
    monkeypatch.chdir(mnt)  # train / sweep write below the current directory
    cases = [["train", *SMOKE], ["train", "-m", *SMOKE, "seed=0,1"], ["eval", f"run_dir={run}"],
             ["train", "resume=true", f"run_dir={run}"], ["render", f"run_dir={run}"]]
    for argv in cases:
        assert main(argv) == EXIT_USER_ERROR, argv
        _one_line_error(capsys.readouterr().err, "is not writable", str(mnt), "Read-only file system")
    assert main(["figures", str(run)]) == EXIT_USER_ERROR  # issue 34 item 13: not exit 1 with an OSError
    _one_line_error(capsys.readouterr().err, "uav-hier figures: cannot write the figures into", str(run),
                    "Read-only file system", "--out")


# ----------------------------------------------------------------------------- full disk, status files
def test_full_disk_is_one_line_and_the_status_file_is_never_empty(tmp_path, capsys, monkeypatch):
    from hetnet_uav.experiment.checkpoint import Checkpointer

    run = tmp_path / "run"
    counter = {"n": 0}

    def enospc(self, name):
        if name == "model":
            counter["n"] += 1
            if counter["n"] == 2:
                raise OSError(errno.ENOSPC, "No space left on device", str(self.history))

    real_open = open

    def full_open(file, mode="r", *a, **kw):  # the disk is full for the status file too
        if "job_status.json" in str(file) and "w" in mode:
            raise OSError(errno.ENOSPC, "No space left on device", str(file))
        return real_open(file, mode, *a, **kw)

    (run).mkdir()
    (run / "job_status.json").write_text('{"status": "interrupted"}')  # a previous status stays whole
    run_dir_files = {"checkpoint.json"}
    monkeypatch.setattr(Checkpointer, "_stage", enospc)
    monkeypatch.setattr("builtins.open", full_open)
    code = main(["train", *SMOKE, f"hydra.run.dir={run}", "overwrite=true"])
    monkeypatch.setattr("builtins.open", real_open)
    err = capsys.readouterr().err
    assert code == EXIT_USER_ERROR
    _one_line_error(err, "No space left on device", "previous checkpoint")
    _one_line_error(err, "could not write", "job_status.json")
    assert json.loads((run / "job_status.json").read_text()) == {"status": "interrupted"}  # not empty, not torn
    assert run_dir_files <= {p.name for p in run.iterdir()}
    assert Checkpointer(run).load_state().uav_steps == 300  # the last good checkpoint is consistent


def test_a_real_full_tmpfs(mount_point, capsys):
    mnt, _ = mount_point
    filler = mnt / "filler"
    stat = os.statvfs(mnt)
    with open(filler, "wb") as f:  # leave ~150 kB: the run starts, then a checkpoint or a row hits ENOSPC
        f.write(b"\0" * max(0, stat.f_bavail * stat.f_frsize - 150_000))
    run = mnt / "run"
    code = main(["train", *SMOKE, "train.checkpoint_every_uav_steps=30", f"hydra.run.dir={run}"])
    err = capsys.readouterr().err
    assert code == EXIT_USER_ERROR, err
    _one_line_error(err, "No space left on device")
    status = run / "job_status.json"
    if status.exists():
        assert json.loads(status.read_text())["status"] == "failed"  # whole JSON, never empty
    from hetnet_uav.experiment.checkpoint import Checkpointer

    if (run / "checkpoint.json").exists():
        state = Checkpointer(run).load_state()  # verifies every file the pointer names
        assert state.uav_steps > 0


# ----------------------------------------------------------------------------- busy / taken directories
def test_a_busy_run_directory_exits_2_and_leaves_the_other_jobs_status(tmp_path, capsys):
    from hetnet_uav.experiment.checkpoint import RunLock

    run = tmp_path / "run"
    run.mkdir()
    (run / "job_status.json").write_text('{"status": "completed"}')
    with RunLock(run):
        assert main(["train", *SMOKE, f"hydra.run.dir={run}"]) == EXIT_USER_ERROR
    _one_line_error(capsys.readouterr().err, "in use by another job")
    assert json.loads((run / "job_status.json").read_text()) == {"status": "completed"}
    assert not (run / "episodes.csv").exists()


def test_training_into_a_finished_run_needs_overwrite(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", *SMOKE, f"hydra.run.dir={run}"]) == 0
    overrides = (run / ".hydra" / "overrides.yaml").read_text()
    before = (run / "episodes.csv").read_bytes()
    capsys.readouterr()
    assert main(["train", *SMOKE, "seed=5", f"hydra.run.dir={run}"]) == EXIT_USER_ERROR
    _one_line_error(capsys.readouterr().err, "already holds a run", "overwrite=true")
    assert (run / "episodes.csv").read_bytes() == before
    assert (run / ".hydra" / "overrides.yaml").read_text() == overrides  # refused before Hydra rewrote it
    assert main(["train", "resume=true", f"run_dir={run}", "train.total_uav_steps=900"]) == 0
    assert (run / ".hydra" / "overrides.yaml").read_text() == overrides  # a resume keeps .hydra as it was
    assert main(["train", "resume=true", f"run_dir={run}", "scenario.num_uavs=2"]) == EXIT_USER_ERROR
    _one_line_error(capsys.readouterr().err, "cannot change the run's config", "scenario.num_uavs (3 -> 2)")


# ----------------------------------------------------------------------------- item 9: a degraded run
def test_every_call_failing_is_completed_degraded_with_exit_4(tmp_path, capsys):
    run = tmp_path / "run"
    dead = "http://127.0.0.1:9/v1"  # discard port: connection refused
    code = main(["train", *SMOKE, "method=hier_llm", "llm=openai", f"llm.edge.base_url={dead}",
                 f"llm.haps.base_url={dead}", "llm.edge.max_retries=0", "llm.haps.max_retries=0",
                 "cognition.trigger=always", "cognition.breaker_failures=3",
                 "llm.edge.timeout_s=0.5", "llm.haps.timeout_s=0.5", f"hydra.run.dir={run}"])
    err = capsys.readouterr().err
    assert code == EXIT_DEGRADED, err
    assert "Traceback" not in err
    status = json.loads((run / "job_status.json").read_text())
    assert status["status"] == "completed_degraded" and status["exit_code"] == EXIT_DEGRADED
    assert status["failure_fraction"]["edge"] > 0.9 and status["llm"]["edge"]["degraded"] >= 1
    assert status["llm"]["haps"]["failures"] + status["llm"]["haps"]["skipped"] >= 1
    final = [ln for ln in err.splitlines() if ln.startswith("uav-hier train: completed_degraded: LLM edge")]
    assert final and "exit 4" in final[-1] and "haps" in final[-1]
    # (the one-time "llm.edge: degraded after ..." log line is asserted in test_reliability_llm.py)
    from hetnet_uav.analysis.loading import load_runs

    problems = load_runs(run).problems()
    assert any(p.startswith("degraded:") for p in problems)
    assert Path(run / "eval.csv").is_file()
