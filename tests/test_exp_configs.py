"""conf/exp and conf/hydra/launcher: each sweep composes to the expected list of jobs."""

from __future__ import annotations

import functools
import importlib.util
import itertools

import pytest

from hetnet_uav.analysis.sweeps import expected_jobs, sweep_jobs
from hetnet_uav.config import compose

LEARNED = ("ddqn", "envelope", "hier_llm", "edge_only", "haps_only")  # the ablations included (issue 32)
REFERENCES = ("scripted", "scripted_naive", "hover_best_node", "random")  # evaluation-only jobs
METHODS = LEARNED + REFERENCES
SEEDS = [0, 1, 2]


@functools.lru_cache(maxsize=1)
def _defaults():
    cfg = compose([])
    return cfg.scenario.num_uavs, cfg.scenario.num_tbs


def _as_sets(jobs):
    return {frozenset(job) for job in jobs}


@pytest.mark.parametrize("m", [5, 10, 15, 20, 25, 30])
def test_uav_count_configs(m):
    cfg = compose([f"+exp=m{m}"])
    assert cfg.scenario.num_uavs == m
    assert cfg.scenario.num_tbs == _defaults()[1]  # B untouched


@pytest.mark.parametrize("b", range(9))
def test_tbs_count_configs(b):
    cfg = compose([f"+exp=tbs{b}"])
    assert cfg.scenario.num_tbs == b
    assert cfg.scenario.num_uavs == _defaults()[0]


@pytest.mark.parametrize("exp", ["fig3a", "fig3b"])
def test_training_curve_sweeps(exp):
    jobs = sweep_jobs([f"+exp={exp}"])
    expected = [[f"method={m}", f"seed={s}", f"+exp={exp}"] for m, s in itertools.product(METHODS, SEEDS)]
    assert len(jobs) == len(METHODS) * 3  # 15 training jobs + 12 reference evaluations
    assert _as_sets(jobs) == _as_sets(expected)
    cfg = compose([f"+exp={exp}", "method=hier_llm", "seed=2"])
    assert (cfg.scenario.num_uavs, cfg.scenario.num_tbs, cfg.method.name, cfg.seed) == (20, 4, "hier_llm", 2)


def test_fig3c_sweep_methods_by_tbs_by_seed():
    jobs = sweep_jobs(["+exp=fig3c"])
    expected = [[f"method={m}", f"scenario.num_tbs={b}", f"seed={s}", "+exp=fig3c"]
                for m, b, s in itertools.product(METHODS, range(9), SEEDS)]
    assert len(jobs) == len(METHODS) * 9 * 3
    assert _as_sets(jobs) == _as_sets(expected)
    cfg = compose(["+exp=fig3c", "method=envelope", "scenario.num_tbs=0", "seed=1"])
    assert (cfg.scenario.num_uavs, cfg.scenario.num_tbs, cfg.method.name) == (20, 0, "envelope")


def test_fig3d_sweep_methods_by_uavs_by_seed():
    jobs = sweep_jobs(["+exp=fig3d"])
    expected = [[f"method={m}", f"scenario.num_uavs={n}", f"seed={s}", "+exp=fig3d"]
                for m, n, s in itertools.product(METHODS, [5, 10, 15, 20, 25, 30], SEEDS)]
    assert len(jobs) == len(METHODS) * 6 * 3
    assert _as_sets(jobs) == _as_sets(expected)
    for job in (jobs[0], jobs[-1]):  # first and last job compose and validate
        values = dict(o.split("=", 1) for o in job)
        cfg = compose(job)
        assert cfg.scenario.num_uavs == int(values["scenario.num_uavs"])
        assert cfg.scenario.num_tbs == 4
        assert cfg.method.name == values["method"] and cfg.seed == int(values["seed"])


def test_fig3d_large_sweep_goes_beyond_the_paper():
    """Issue 14: M = 30 ... 1000 at B = 4, quick profile, every method, three seeds."""
    jobs = sweep_jobs(["+exp=fig3d_large"])
    methods = ("ddqn", "envelope", "hier_llm") + REFERENCES  # beyond the paper: no ablations
    expected = [[f"method={m}", f"scenario.num_uavs={n}", f"seed={s}", "+exp=fig3d_large"]
                for m, n, s in itertools.product(methods, [30, 100, 300, 1000], SEEDS)]
    assert len(jobs) == len(methods) * 4 * 3 == 84  # 36 training jobs + 48 reference evaluations
    assert _as_sets(jobs) == _as_sets(expected)
    assert sum(1 for j in jobs if any(o.split("=")[1] in LEARNED for o in j if o.startswith("method="))) == 36
    for job in (jobs[0], jobs[-1], ["method=hier_llm", "scenario.num_uavs=1000", "seed=2",
                                    "+exp=fig3d_large"]):
        values = dict(o.split("=", 1) for o in job)
        cfg = compose(job)
        assert cfg.scenario.num_uavs == int(values["scenario.num_uavs"]) and cfg.scenario.num_tbs == 4
        assert cfg.method.name == values["method"] and cfg.train.profile == "quick"
        assert cfg.train.total_uav_steps == compose(["train=quick"]).train.total_uav_steps
    assert compose(["+exp=fig3d_large", "train=smoke"]).train.profile == "smoke"  # the command line still wins


def test_command_line_replaces_a_sweep_list():
    jobs = sweep_jobs(["+exp=fig3d", "seed=7,8", "scenario.num_uavs=5"])
    assert _as_sets(jobs) == _as_sets([[f"method={m}", "scenario.num_uavs=5", f"seed={s}", "+exp=fig3d"]
                                       for m, s in itertools.product(METHODS, [7, 8])])


def test_expected_jobs_is_a_cartesian_product():
    jobs = expected_jobs({"a": "1,2", "b": "x,y,z"}, ["c=3"])
    assert len(jobs) == 6
    assert ["a=2", "b=z", "c=3"] in jobs


@pytest.mark.parametrize("exp", ["fig3a", "fig3b", "fig3c", "fig3d", "fig3d_large"])
def test_sweeps_use_the_joblib_launcher_and_their_own_directory(exp):
    cfg = compose([f"+exp={exp}"], return_hydra_config=True, validate=False)
    assert cfg.hydra.launcher._target_ == "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"
    from hetnet_uav.config.root import sweep_n_jobs

    assert cfg.hydra.launcher.n_jobs == sweep_n_jobs(cfg.train.torch_threads)  # cores // torch threads
    assert f"multirun/{exp}/" in cfg.hydra.sweep.dir
    cfg = compose([f"+exp={exp}", "hydra.launcher.n_jobs=2"], return_hydra_config=True, validate=False)
    assert cfg.hydra.launcher.n_jobs == 2


def test_every_sweep_defaults_to_joblib():
    """Issue 13: a plain -m runs on joblib too, not only the fig3* sweeps (a single run uses no launcher)."""
    cfg = compose(["+exp=m10"], return_hydra_config=True, validate=False)
    assert cfg.hydra.launcher._target_.endswith("JoblibLauncher")


@pytest.mark.parametrize("name", ["slurm", "submitit"])
def test_slurm_launcher_composes(name):
    if importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None:
        pytest.skip("hydra-submitit-launcher not installed (pip install 'hetnet-uav[slurm]')")
    cfg = compose(["+exp=fig3c", f"hydra/launcher={name}", "hydra.launcher.partition=cpu"],
                  return_hydra_config=True, validate=False)
    launcher = cfg.hydra.launcher
    assert launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert (launcher.cpus_per_task, launcher.mem_gb, launcher.timeout_min, launcher.partition) == (1, 4, 180, "cpu")
    assert "additional_parameters" in launcher  # the plugin's schema is extended, not replaced


def test_ray_launcher_composes():
    if importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None:
        pytest.skip("hydra-ray-launcher not installed (pip install 'hetnet-uav[ray]')")
    cfg = compose(["+exp=fig3d", "hydra/launcher=ray_cluster", "hydra.launcher.ray.init.address=auto"],
                  return_hydra_config=True, validate=False)
    assert cfg.hydra.launcher._target_ == "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"
    assert cfg.hydra.launcher.ray.init.address == "auto"
    assert cfg.hydra.launcher.ray.remote.num_cpus == 1
    assert cfg.hydra.launcher.ray.remote.num_gpus == 0
    cfg = compose(["+exp=fig3d_large", "hydra/launcher=ray_cluster", "hydra.launcher.ray.remote.num_gpus=1"],
                  return_hydra_config=True, validate=False)  # one job per GPU (README)
    assert cfg.hydra.launcher.ray.remote.num_gpus == 1 and cfg.hydra.launcher.ray.remote.num_cpus == 1
