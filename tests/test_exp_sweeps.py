"""Sweeps on real launchers: joblib (stand-in app and the real `uav-hier train`), Ray (optional).

The stand-in app is a Hydra app over the project's conf/ whose task writes synthetic CSVs
(and fails for one seed), so the launcher, the sweep configs and the analysis are tested
together in seconds; the real-CLI test trains two `train=smoke` jobs.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from hetnet_uav.analysis.figures import make_figures
from hetnet_uav.analysis.loading import load_runs

STAND_IN = textwrap.dedent('''
    import os, sys
    import hydra
    import numpy as np
    from hetnet_uav.analysis.synthetic import episode_table
    from hetnet_uav.config import conf_dir, register_configs

    FAIL_SEED = int(os.environ.get("STAND_IN_FAIL_SEED", "-1"))

    @hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
    def main(cfg):
        if cfg.seed == FAIL_SEED:
            raise RuntimeError("stand-in failure")
        kw = dict(method=cfg.method.name, seed=cfg.seed, num_uavs=cfg.scenario.num_uavs,
                  num_tbs=cfg.scenario.num_tbs)
        episode_table({"transport_reward": np.full(30, float(cfg.seed))}, phase="train", **kw).to_csv(
            "episodes.csv", index=False)
        episode_table({"comm_reward": np.full(5, 10.0 + cfg.seed)}, phase="eval", **kw).to_csv(
            "eval.csv", index=False)

    if __name__ == "__main__":
        register_configs()
        main()
''')


def _env(**extra):
    env = dict(os.environ)
    env.update({"PYTHONUNBUFFERED": "1", "HYDRA_FULL_ERROR": "0", **extra})
    return env


def _stand_in(tmp_path: Path) -> Path:
    app = tmp_path / "stand_in_app.py"
    app.write_text(STAND_IN)
    return app


def _job_dirs(sweep: Path):
    return sorted(p for p in sweep.iterdir() if (p / ".hydra" / "config.yaml").is_file())


def test_joblib_sweep_with_a_failed_job_draws_the_rest(tmp_path):
    app, sweep = _stand_in(tmp_path), tmp_path / "sweep"
    cmd = [sys.executable, str(app), "-m", "+exp=fig3a", "method=ddqn,hier_llm", "seed=0,1",
           "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=_env(STAND_IN_FAIL_SEED="1"), capture_output=True, text=True,
                          timeout=240)
    assert proc.returncode != 0  # Hydra reports the failed jobs after the batch has run
    jobs = _job_dirs(sweep)
    assert len(jobs) == 4  # all four jobs ran, in the sweep's own directory, with short names
    assert [j.name for j in jobs] == ["0_ddqn_M20_B4_s0", "1_ddqn_M20_B4_s1", "2_hier_llm_M20_B4_s0",
                                      "3_hier_llm_M20_B4_s1"]
    assert (sweep / "multirun.yaml").is_file()
    runs = load_runs(sweep)
    assert sorted((r.method, r.seed, r.status) for r in runs.runs) == [
        ("ddqn", 0, "complete"), ("ddqn", 1, "incomplete"), ("hier_llm", 0, "complete"), ("hier_llm", 1, "incomplete")]
    assert all(r.num_uavs == 20 and r.num_tbs == 4 for r in runs.runs)  # fig3a's setting
    assert runs.missing == []  # every expected job has a directory
    out = make_figures(sweep, tmp_path / "figs", formats=("png",))
    problems = out["problems.txt"].read_text().splitlines()
    assert len(problems) == 2 and all("seed=1" in p and "no eval.csv" in p for p in problems)
    table = pd.read_csv(out["summary.csv"])
    assert set(table.method) == {"ddqn", "hier_llm"}
    assert table.comm_reward_mean.tolist() == pytest.approx([10.0, 10.0])  # seed 0 only: 10 + 0


@pytest.mark.slow
def test_smoke_multirun_with_the_real_cli_and_figures_command(tmp_path):
    """`uav-hier train -m` with the joblib launcher: 2 smoke jobs -> 2 run dirs -> `uav-hier figures`."""
    sweep = tmp_path / "sweep"
    train = [sys.executable, "-m", "hetnet_uav.cli.main", "train", "-m", "train=smoke", "method=ddqn",
             "scenario.num_uavs=5", "scenario.t_max_s=2.0", "train.eval_duration_s=4.0", "seed=0,1",
             "hydra/launcher=local", "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}"]
    proc = subprocess.run(train, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    jobs = _job_dirs(sweep)
    assert len(jobs) == 2
    for job in jobs:
        assert (job / "episodes.csv").is_file() and (job / "eval.csv").is_file()
    runs = load_runs(sweep)
    assert [r.status for r in runs.runs] == ["complete", "complete"] and {r.seed for r in runs.runs} == {0, 1}
    figs = tmp_path / "figs"
    proc = subprocess.run([sys.executable, "-m", "hetnet_uav.cli.main", "figures", str(sweep), "--out", str(figs)],
                          cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ("fig3a_transport_reward", "fig3b_survival", "fig3c_comm_reward_vs_tbs", "fig3d_ho_prob_vs_uavs"):
        assert (figs / f"{name}.png").is_file() and (figs / f"{name}.pdf").is_file()
    table = pd.read_csv(figs / "summary.csv")
    assert table[["method", "num_uavs", "n_seeds"]].values.tolist() == [["ddqn", 5, 2]]
    per_seed = [pd.read_csv(job / "eval.csv")["comm_reward"].mean() for job in jobs]
    assert table.comm_reward_mean.iloc[0] == pytest.approx(sum(per_seed) / 2)


@pytest.mark.slow
@pytest.mark.optional
def test_ray_launcher_runs_a_two_job_sweep_on_a_local_ray_instance(tmp_path):
    if importlib.util.find_spec("ray") is None or importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None:
        pytest.skip("ray / hydra-ray-launcher not installed (pip install 'hetnet-uav[ray]')")
    app, sweep = _stand_in(tmp_path), tmp_path / "sweep"
    cmd = [sys.executable, str(app), "-m", "+exp=fig3a", "method=ddqn", "seed=0,1", "hydra/launcher=ray_cluster",
           "hydra.launcher.ray.init.num_cpus=2", f"hydra.sweep.dir={sweep}"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=_env(RAY_USAGE_STATS_ENABLED="0"), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, (proc.stdout[-1500:], proc.stderr[-1500:])
    assert "Ray Launcher is launching 2 jobs" in proc.stdout + proc.stderr
    assert len(_job_dirs(sweep)) == 2
    runs = load_runs(sweep)
    assert [(r.seed, r.status) for r in runs.runs] == [(0, "complete"), (1, "complete")]
