"""The README's workflow through the real command line: train, resume, eval, render, figures."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

SMOKE = ["train=smoke", "scenario.num_uavs=3", "scenario.t_max_s=2.0", "train.progress=log", "train.tensorboard=false"]


def uav_hier(*args, cwd: Path, expect: int = 0) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "hetnet_uav", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == expect, f"{args}: rc={proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
    return proc


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> Path:
    cwd = tmp_path_factory.mktemp("e2e")
    uav_hier("train", *SMOKE, cwd=cwd)
    runs = sorted((cwd / "outputs").glob("*/*"))
    assert len(runs) == 1
    return runs[0]


def test_train_writes_the_documented_run_directory(smoke_run):
    for name in ("episodes.csv", "eval.csv", "steps.csv", "model.zip", "checkpoint.json", ".hydra/config.yaml",
                 "eval_trajectory.npz"):
        assert (smoke_run / name).exists(), name
    assert json.loads((smoke_run / "job_status.json").read_text())["status"] == "completed"
    ev = pd.read_csv(smoke_run / "eval.csv")
    # 3 UAVs, T_max = 2 s, eval window 5 s: flights start at 0, 2, 4 s (if none crashes) -> >= 3 rows
    assert len(ev) >= 3 and set(ev.phase) == {"eval"}
    ep = pd.read_csv(smoke_run / "episodes.csv")
    # 2000 UAV steps / 3 UAVs = 666 control steps = 33 s of flights lasting at most 40 steps
    assert len(ep) >= 3 * (666 // 40) and (ep.survival_steps <= 40).all()


def test_resume_in_place_extends_the_run_without_duplicating_rows(smoke_run):
    before = pd.read_csv(smoke_run / "episodes.csv")
    uav_hier("train", "resume=true", f"run_dir={smoke_run}", "train.total_uav_steps=4000", cwd=smoke_run.parent)
    after = pd.read_csv(smoke_run / "episodes.csv")
    assert len(after) > len(before)
    assert list(after.episode) == list(range(len(after)))  # one contiguous index
    pd.testing.assert_frame_equal(after.iloc[: len(before)], before)
    assert json.loads((smoke_run / "checkpoint.json").read_text())["uav_steps"] >= 4000
    assert len(list(smoke_run.parent.iterdir())) == 1, "resume must not create a new run directory"


def test_eval_render_and_figures_on_the_run(smoke_run, tmp_path):
    uav_hier("eval", f"run_dir={smoke_run}", cwd=tmp_path)
    assert len(pd.read_csv(smoke_run / "eval.csv")) >= 3
    out = uav_hier("render", f"run_dir={smoke_run}", cwd=tmp_path)
    assert (smoke_run / "figures" / "trajectory_3d.png").stat().st_size > 10_000, out.stdout
    uav_hier("figures", str(smoke_run), "--out", str(tmp_path / "figs"), cwd=tmp_path)
    assert (tmp_path / "figs" / "summary.csv").exists()


def test_user_mistakes_are_one_line(tmp_path):
    proc = uav_hier("eval", "run_dir=/no/such/run", cwd=tmp_path, expect=2)
    assert "not a run directory" in proc.stderr and "Traceback" not in proc.stderr
    proc = uav_hier("figures", str(tmp_path), cwd=tmp_path, expect=2)
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    proc = uav_hier("train", "resume=true", f"run_dir={tmp_path}", cwd=tmp_path, expect=2)
    assert "not a run directory" in proc.stderr


def test_shell_completion_completes_commands_and_config_keys(tmp_path):
    import os

    def query(line: str) -> str:
        env = {**os.environ, "COMP_LINE": line, "COMP_POINT": str(len(line))}
        proc = subprocess.run([sys.executable, "-m", "hetnet_uav", "-sc", "query=bash"], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout

    assert query("uav-hier tr").split() == ["train"]
    assert set(query("uav-hier train scenario.num_").split()) == {"scenario.num_tbs=", "scenario.num_uavs="}
    assert "physics=pybullet" in query("uav-hier train physics=").split()
    script = uav_hier("train", "--shell-completion", "install=bash", cwd=tmp_path).stdout
    assert script.rstrip().endswith("hydra_bash_completion uav-hier")
