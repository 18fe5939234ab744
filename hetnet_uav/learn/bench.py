"""``uav-hier bench train``: UAV transitions per second while learning, beside the env-only rate.

For each M and method: the env-only rate (random actions through ``SwarmVecEnv``, the
path the learner steps), the learning rate (``model.learn`` after ``learning_starts``, at
the configured ``learner.train_freq`` / ``gradient_steps``), their ratio (target <= 3),
the greedy-evaluation rate, and the estimated wall time of a ``train=paper`` run
(``total_uav_steps`` / learning rate + the paper profile's evaluation).
"""

from __future__ import annotations

import time
from typing import Iterable, Sequence

import numpy as np


def _ints(v) -> list[int]:
    return [int(v)] if isinstance(v, (int, np.integer)) else [int(x) for x in v]


def _compose(num_uavs: int, num_tbs: int, method: str, extra: Sequence[str] = ()):
    from hetnet_uav.config import compose

    return compose([f"scenario.num_uavs={num_uavs}", f"scenario.num_tbs={num_tbs}", f"method={method}",
                    "train.tensorboard=false", *extra])


def env_only_rate(cfg, vector_steps: int) -> float:
    """UAV transitions/s of ``SwarmVecEnv`` stepped with uniformly random actions."""
    from hetnet_uav.env.core import SwarmEnv
    from hetnet_uav.env.vec import SwarmVecEnv

    vec = SwarmVecEnv(SwarmEnv(cfg))
    vec.reset()
    rng = np.random.default_rng(0)
    n_act, m = int(vec.action_space.n), vec.num_envs
    for _ in range(20):  # JIT / caches
        vec.step(rng.integers(n_act, size=m))
    t0 = time.perf_counter()
    for _ in range(vector_steps):
        vec.step(rng.integers(n_act, size=m))
    dt = time.perf_counter() - t0
    vec.close()
    return vector_steps * m / dt


def learn_rate(cfg, uav_steps: int) -> tuple[float, float, float]:
    """(UAV transitions/s while learning, greedy-eval UAV transitions/s, ms per gradient step)."""
    from hetnet_uav.env.core import SwarmEnv
    from hetnet_uav.env.vec import SwarmVecEnv

    from .factory import make_learner

    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec)
    warm = int(cfg.learner.learning_starts) + 50 * vec.num_envs
    model.learn(warm)  # fill the buffer past learning_starts; every later step trains at train_freq
    t0 = time.perf_counter()
    model.learn(uav_steps, reset_num_timesteps=False)
    rate = uav_steps / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    model.train(gradient_steps=50, batch_size=int(cfg.learner.batch_size))
    grad_ms = (time.perf_counter() - t0) / 50 * 1e3
    env = vec.env
    obs, _ = env.reset(seed=1)
    n = max(50, uav_steps // (4 * vec.num_envs))
    t0 = time.perf_counter()
    for _ in range(n):
        obs = env.step(model.predict(obs, deterministic=True)[0])[0]
    eval_rate = n * vec.num_envs / (time.perf_counter() - t0)
    vec.close()
    return rate, eval_rate, grad_ms


def run(num_uavs: int | Iterable[int] = 20, num_tbs: int = 4, methods: Sequence[str] = ("ddqn", "envelope"),
        quick: bool = False, uav_steps: int | None = None, **options) -> list[dict]:
    """Benchmark records ``{"bench", "backend", "num_uavs", "value", "unit"}``.

    :param num_uavs: M (an int or several).
    :param num_tbs: B.
    :param methods: ``ddqn`` and/or ``envelope`` (``hier_llm`` etc. train with DoubleDQN).
    :param quick: shorter measurement.
    :param uav_steps: UAV transitions timed while learning (default 20000, quick 4000).
    """
    from hetnet_uav.learn.factory import set_torch_threads

    records: list[dict] = []
    steps = int(uav_steps or (4000 if quick else 20000))
    paper = _compose(20, num_tbs, "ddqn", ["train=paper"]).train
    n_eval = len(paper.eval_seeds) * float(paper.eval_duration_s)
    for m in _ints(num_uavs):
        base = _compose(m, num_tbs, "ddqn")
        set_torch_threads(base)
        backend = str(base.physics.backend)
        env_rate = env_only_rate(base, max(50, steps // m))
        records.append({"bench": "env_only_uav_steps_per_s", "backend": backend, "num_uavs": m,
                        "value": env_rate, "unit": "UAV transitions/s"})
        for method in methods:
            cfg = _compose(m, num_tbs, method)
            rate, eval_rate, grad_ms = learn_rate(cfg, steps)
            eval_s = n_eval / float(cfg.physics.dt_s) * m / eval_rate
            paper_min = (float(paper.total_uav_steps) / rate + eval_s) / 60.0
            tag = f"{backend}/{method}"
            records += [
                {"bench": "learn_uav_steps_per_s", "backend": tag, "num_uavs": m, "value": rate,
                 "unit": f"UAV transitions/s (train_freq={cfg.learner.train_freq}, batch={cfg.learner.batch_size})"},
                {"bench": "learn_over_env_time", "backend": tag, "num_uavs": m, "value": env_rate / rate,
                 "unit": "x env-only time (target <= 3)"},
                {"bench": "gradient_step_ms", "backend": tag, "num_uavs": m, "value": grad_ms,
                 "unit": f"ms per gradient step (batch {cfg.learner.batch_size})"},
                {"bench": "greedy_eval_uav_steps_per_s", "backend": tag, "num_uavs": m, "value": eval_rate,
                 "unit": "UAV transitions/s"},
                {"bench": "paper_run_estimate", "backend": tag, "num_uavs": m, "value": paper_min,
                 "unit": f"min for train=paper ({int(paper.total_uav_steps)} UAV steps + eval)"},
            ]
    return records
