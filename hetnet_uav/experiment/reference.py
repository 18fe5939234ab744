"""Runs of the reference methods (``method=random|hover_best_node|scripted``): no learning.

A reference run writes what applies of a learned run (docs/outputs.md): ``run_config.yaml``,
``eval.csv`` (greedy-evaluation rows on ``train.eval_seeds`` over ``train.eval_duration_s``,
exactly as after training) and ``eval_trajectory.npz``. There is no ``model.zip``,
``episodes.csv`` or ``steps.csv``: nothing is trained. The ``method`` column is
:func:`hetnet_uav.learn.reference.reference_label` (``scripted_naive`` for
``method=scripted method.avoid_neighbours=false``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from omegaconf import OmegaConf

from hetnet_uav.learn.evaluate import TrajectoryRecorder, rollout
from hetnet_uav.learn.reference import make_reference_policy, reference_label

from .recorder import EpisodeRecorder


def evaluate_reference(cfg, run_dir: str | os.PathLike, build_env, run_meta, csv_name: str = "eval.csv",
                       trajectory_name: str = "eval_trajectory.npz") -> int:
    """Roll the reference policy out on every evaluation seed -> ``eval.csv`` rows (returned count).

    As after training, the rows go to ``<csv_name>.partial``, renamed to ``csv_name`` when every
    seed is done (an interrupted evaluation leaves no ``eval.csv`` behind).

    :param build_env: ``runner.build_env`` (passed in to avoid an import cycle).
    :param run_meta: ``runner.run_meta``.
    """
    path = Path(run_dir)
    tc = cfg.train
    meta = run_meta(cfg, path, "eval")
    meta["method"] = reference_label(cfg.method)
    partial = path / f"{csv_name}.partial"
    rec = EpisodeRecorder(partial, meta)
    try:
        for k, seed in enumerate(list(tc.eval_seeds)):
            env = build_env(cfg, path)
            traj = TrajectoryRecorder(env) if k == 0 and bool(tc.get("eval_trajectory", True)) else None
            n_steps = max(1, int(round(float(tc.eval_duration_s) / float(env.dt_s))))
            policy = make_reference_policy(env, cfg.method, seed=int(seed))
            rows = rollout(env, policy, int(seed), n_steps, trajectory=traj)
            rec.meta["seed"] = int(seed)
            rec.add(rows)
            if traj is not None:
                traj.save(path / trajectory_name)
            env.close()
    finally:
        rec.close()
    os.replace(partial, path / csv_name)
    return rec.rows


def run_reference(cfg, run_dir: str | os.PathLike, build_env, run_meta, config_name: str) -> dict:
    """The whole ``uav-hier train method=<reference>`` job: config, then evaluation."""
    t0 = time.perf_counter()
    path = Path(run_dir)
    OmegaConf.save(cfg, path / config_name, resolve=True)
    n = evaluate_reference(cfg, path, build_env, run_meta)
    return {"uav_steps": 0, "episodes": 0, "eval_episodes": n, "wall_time_s": time.perf_counter() - t0,
            "run_dir": str(path), "reference": True, "status": "completed", "llm": {}}
