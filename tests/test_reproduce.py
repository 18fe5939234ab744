"""``uav-hier reproduce``: the plan of the paper's grids, bad arguments, and the smoke profile end
to end with an interruption between jobs and a resume (issue 32)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hetnet_uav.analysis.results import read_entry_meta
from hetnet_uav.cli import reproduce as rp

ROOT = Path(__file__).resolve().parents[1]


def test_plan_trains_the_shared_setting_once_and_keys_the_regime():
    jobs, figs = rp.plan(rp.PROFILES["quick"])
    keys = [j.key for j in jobs]
    assert len(keys) == len(set(keys))
    # settings: (20, 4) once + B = 0..8 shared carrier + B != 4 separate + M != 20 at B = 4
    assert len(jobs) == (1 + 9 + 8 + 5) * 9 * 3
    shared = set(figs["fig3a"])
    assert shared == set(figs["fig3b"]) and shared <= set(figs["fig3d"])
    assert shared <= set(figs["fig3c_separate_carriers"])
    assert not shared & set(figs["fig3c"])  # Fig. 3c's own regime: B = 4 trained in it, not borrowed
    assert "ddqn_M20_B4_xtier_s0" in figs["fig3c"] and "ddqn_M20_B4_sepcar_s0" in shared
    job = next(j for j in jobs if j.key == "ddqn_M20_B4_xtier_s0")
    assert "radio.cross_tier_interference=true" in job.overrides and "train=quick" in job.overrides


def test_per_method_budget():
    jobs, _ = rp.plan(
        rp.PROFILES["quick"],
        methods=("ddqn", "envelope"),
        only=["fig3a"],
        method_train={"envelope": "paper"},
        method_extra={"envelope": ["learner.batch_size=64"]},
    )
    by = {j.method: j.overrides for j in jobs}
    assert "train=paper" in by["envelope"] and "learner.batch_size=64" in by["envelope"]
    assert "train=quick" in by["ddqn"] and "learner.batch_size=64" not in by["ddqn"]


@pytest.mark.parametrize(
    "argv, words",
    [
        (["nope"], "profile 'nope': allowed: smoke, quick, paper"),
        (["smoke", "--only", "fig9"], "--only fig9: unknown figure; allowed: fig3a"),
        (["smoke", "--methods", "dqn"], "--methods dqn: unknown method"),
        (["smoke", "--budget", "envelope=huge"], "allowed train profiles: smoke, quick, paper"),
        (["smoke", "--launcher", "k8s"], "--launcher 'k8s': allowed: local, ray, slurm, hydra-local"),
        (["smoke", "--seeds", "a"], "--seeds 'a': expected comma-separated integers"),
        (["smoke", "--n-jobs", "0"], "--n-jobs 0: must be >= 1"),
    ],
)
def test_bad_arguments_one_line(argv, words, capsys, tmp_path):
    assert rp.main([*argv, "--out", str(tmp_path / "w"), "--results", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and err.startswith("uav-hier reproduce: ")


def test_a_stale_entry_is_resumed_with_the_larger_budget(tmp_path):
    """An entry made with a smaller budget is not finished: its run resumes from its checkpoint."""
    profile = rp.Profile("t", "smoke", (0,), (4,), (5,))
    small, _ = rp.plan(
        profile, ["ddqn"], ["fig3d"], extra=["scenario.num_uavs=5", "train.total_uav_steps=500"]
    )
    driver = rp.Driver(tmp_path / "w", tmp_path / "r", commit="c0")
    jobs_small = [j for j in small if j.num_uavs == 5]
    assert driver.run_job(jobs_small[0]).action == "fresh"
    big, _ = rp.plan(
        profile, ["ddqn"], ["fig3d"], extra=["scenario.num_uavs=5", "train.total_uav_steps=1000"]
    )
    job = next(j for j in big if j.num_uavs == 5)
    assert job.key == jobs_small[0].key and not driver.finished(job)
    out = driver.run_job(job)
    assert out.action == "resumed", out.detail
    ckpt = json.loads((driver.run_dir(job) / "checkpoint.json").read_text())
    assert ckpt["uav_steps"] == 1000 and ckpt["resumes"] == 1
    meta = read_entry_meta(driver.entry_dir(job))
    assert meta["budget_uav_steps"] == 1000 and driver.finished(job)
    assert driver.run_job(job).action == "skipped"


def _entries(results: Path) -> dict:
    out = {}
    for d in sorted((results / "runs").glob("*")):
        meta = read_entry_meta(d)
        if meta is not None:
            out[d.name] = meta["provenance"]["started"]
    return out


def test_smoke_end_to_end_with_an_interruption(tmp_path):
    work, res = tmp_path / "work", tmp_path / "results"
    # 2 learned methods + 1 reference, 1 seed, B in {0, 4}, M in {5, 20}; 2 s flights so training episodes end
    argv = [
        sys.executable,
        "-m",
        "hetnet_uav",
        "reproduce",
        "smoke",
        "--methods",
        "ddqn,hier_llm,random",
        "--only",
        "fig3a,fig3c,fig3d",
        "--n-jobs",
        "1",
        "--out",
        str(work),
        "--results",
        str(res),
        "--set",
        "scenario.t_max_s=2.0",
        "--set",
        "train.eval_duration_s=4.0",
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        argv, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    deadline = time.monotonic() + 300
    while len(_entries(res)) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    first = proc.communicate(timeout=120)[0]
    assert proc.returncode == 130, first
    assert "interrupted; stopping the running jobs" in first
    before = _entries(res)
    assert 3 <= len(before) < 12

    second = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stdout + second.stderr
    assert f"12 jobs, {len(before)} finished (skipped), {12 - len(before)} to run" in second.stdout
    after = _entries(res)
    assert len(after) == 12
    assert {k: after[k] for k in before} == before  # finished jobs were not run again
    figs = res / "figures"
    for name in (
        "fig3a_transport_reward.png",
        "fig3b_survival.png",
        "fig3c_comm_reward_vs_tbs.png",
        "fig3d_ho_prob_vs_uavs.png",
        "summary.md",
        "claims.md",
        "convergence.csv",
    ):
        assert (figs / name).is_file(), name
    summary = (figs / "summary.md").read_text()
    assert "uav-hier reproduce smoke --methods ddqn,hier_llm,random" in summary and "- commit: `" in summary
    info = json.loads((res / "results_set.json").read_text())
    assert len(info["sessions"]) == 1 and info["sessions"][0]["counts"]["skipped"] == len(before)

    # a fresh clone: the results set alone redraws everything, no run directory needed
    import shutil

    shutil.rmtree(work)
    redraw = subprocess.run(
        [sys.executable, "-m", "hetnet_uav", "figures", str(res), "--out", str(tmp_path / "f2")],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert redraw.returncode == 0, redraw.stderr
    assert (tmp_path / "f2" / "fig3a_transport_reward.png").is_file()
    assert (tmp_path / "f2" / "summary.md").read_text().split("## Converged")[0] == summary.split(
        "## Converged"
    )[0]
    # the whole set is small: a few kB per entry
    size = sum(p.stat().st_size for p in (res / "runs").rglob("*") if p.is_file())
    assert size < 12 * 40_000


def test_cluster_path_one_job_multirun_through_a_hydra_launcher(tmp_path):
    """The Ray / SLURM path (``uav-hier train -m hydra/launcher=...``, one job per call), run with
    Hydra's local launcher: the job lands in <out>/runs/<key> like a local one and is exported."""
    profile = rp.Profile("t", "smoke", (0,), (4,), (5,))
    jobs, _ = rp.plan(profile, ["random"], ["fig3d"], extra=["train.eval_duration_s=2.0"])
    job = next(j for j in jobs if j.num_uavs == 5)
    driver = rp.Driver(tmp_path / "w", tmp_path / "r", launcher="hydra-local", commit="c0")
    argv = driver._train_argv(job, resume=False, overwrite=False)
    assert argv[:3] == ["train", "-m", "hydra/launcher=local"]
    assert f"hydra.sweep.subdir={job.key}" in argv
    ray = rp.Driver(tmp_path / "w", tmp_path / "r", launcher="ray")._train_argv(
        job, resume=True, overwrite=False
    )
    assert "hydra/launcher=ray_cluster" in ray and ray[-1] == "resume=true"
    out = driver.run_job(job)
    assert out.action == "fresh", out.detail
    meta = read_entry_meta(driver.entry_dir(job))
    assert meta["method"] == "random" and meta["num_uavs"] == 5 and meta["eval_rows"] > 0
    assert (driver.run_dir(job) / ".hydra" / "config.yaml").is_file()


def test_dry_run_prints_the_plan_and_runs_nothing(tmp_path):
    lines = []
    argv = ["quick", "--out", str(tmp_path / "w"), "--results", str(tmp_path / "r"), "--dry-run"]
    assert rp.main(argv, log=lines.append) == 0
    assert lines[0].startswith("621 jobs (345 learned, 276 reference), 0 finished, 621 to run")
    assert "  fig3a: 27 jobs (15 learned), 0 finished" in lines
    assert "  fig3c: 243 jobs (135 learned), 0 finished" in lines
    assert not (tmp_path / "r").exists() and not (tmp_path / "w").exists()


def test_interrupt_reaches_a_job_that_ignores_sigint():
    """A job started from a backgrounded shell ignores SIGINT; the driver's stop still reaches its
    runner (SIGTERM, handled like Ctrl-C) instead of killing it after the grace period."""
    from hetnet_uav.cli.reproduce import _interrupt

    code = ("import signal, sys, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "signal.signal(signal.SIGTERM, lambda *a: sys.exit(7)); print('ready', flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    _interrupt([proc], grace_s=20.0)
    assert proc.returncode == 7  # its own handler ran (SIGKILL would give -9)
