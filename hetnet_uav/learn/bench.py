"""``uav-hier bench train``: UAV transitions per second while learning, beside the env-only rate.

For each M and method: the env-only rate (random actions through ``SwarmVecEnv``, the
path the learner steps), the learning rate (``model.learn`` after ``learning_starts``, at
the configured ``learner.train_freq`` / ``gradient_steps``), their ratio (target <= 3),
where the learning wall time goes (gradient steps, ``env.step``, the rest: acting, SB3's
rollout loop, replay adds), the greedy-evaluation rate, and the estimated wall time of a
``train=paper`` run (``total_uav_steps`` / learning rate + the paper profile's evaluation).

With a constant replay ratio (``learner.uav_transitions_per_gradient_step`` = 20) the
gradient steps per UAV transition do not depend on M, so the gradient share stays put as M
grows while the env's per-UAV cost falls: at large M the gradient step is the bottleneck,
which ``--device cuda`` moves to a GPU (``train.device``; the replay buffer then lives on
the device, ``learn/device_buffer.py``).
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


class _Timers:
    """Wall time of ``model.train`` (gradient steps) and ``vec.step_wait`` (the env) inside
    ``model.learn`` [s]; CUDA work is synchronized before the clock stops, so queued kernels
    count where they were queued."""

    def __init__(self, model, vec):
        self.grad_s = self.env_s = 0.0
        self._cuda = model.device.type == "cuda"
        train, step_wait = model.train, vec.step_wait

        def timed_train(*args, **kwargs):
            t0 = time.perf_counter()
            out = train(*args, **kwargs)
            if self._cuda:
                import torch as th

                th.cuda.synchronize()
            self.grad_s += time.perf_counter() - t0
            return out

        def timed_step_wait():
            t0 = time.perf_counter()
            out = step_wait()
            self.env_s += time.perf_counter() - t0
            return out

        model.train, vec.step_wait = timed_train, timed_step_wait  # instance attributes: SB3 calls these

    def reset(self) -> None:
        self.grad_s = self.env_s = 0.0


def learn_rate(cfg, uav_steps: int) -> dict:
    """``rate`` (UAV transitions/s while learning), ``eval_rate`` (greedy eval UAV transitions/s),
    ``grad_ms`` (ms per gradient step, timed alone), ``grad_share`` / ``env_share`` (fractions
    of the learning wall time in gradient steps / in the env step) and ``grad_steps`` (timed)."""
    from hetnet_uav.env.core import SwarmEnv
    from hetnet_uav.env.vec import SwarmVecEnv

    from .factory import make_learner

    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec)
    timers = _Timers(model, vec)
    warm = int(cfg.learner.learning_starts) + 50 * vec.num_envs
    model.learn(warm)  # fill the buffer past learning_starts; every later step trains at train_freq
    timers.reset()
    n_updates, n_steps = model._n_updates, model.num_timesteps
    t0 = time.perf_counter()
    model.learn(uav_steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    rate = (model.num_timesteps - n_steps) / wall  # SB3 rounds up to whole rollouts of train_freq
    grad_steps = model._n_updates - n_updates
    grad_share, env_share = timers.grad_s / wall, timers.env_s / wall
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
    return {"rate": rate, "eval_rate": eval_rate, "grad_ms": grad_ms, "grad_share": grad_share,
            "env_share": env_share, "grad_steps": grad_steps}


def run(num_uavs: int | Iterable[int] = 20, num_tbs: int = 4, methods: Sequence[str] = ("ddqn", "envelope"),
        quick: bool = False, uav_steps: int | None = None, device: str = "cpu", **options) -> list[dict]:
    """Benchmark records ``{"bench", "backend", "num_uavs", "value", "unit"}``.

    :param num_uavs: M (an int or several).
    :param num_tbs: B.
    :param methods: ``ddqn`` and/or ``envelope`` (``hier_llm`` etc. train with DoubleDQN).
    :param quick: shorter measurement.
    :param uav_steps: UAV transitions timed while learning (default 20000, quick 4000; at
        least 8 vector steps, two updates at ``train_freq`` = 4, whatever M).
    :param device: ``train.device`` of the learner (``cuda``: GPU, device replay buffer).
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
        m_steps = max(steps, 8 * m)
        for method in methods:
            cfg = _compose(m, num_tbs, method, [f"train.device={device}"])
            res = learn_rate(cfg, m_steps)
            rate, eval_rate, grad_ms = res["rate"], res["eval_rate"], res["grad_ms"]
            eval_s = n_eval / float(cfg.physics.dt_s) * m / eval_rate
            paper_min = (float(paper.total_uav_steps) / rate + eval_s) / 60.0
            tag = f"{backend}/{method}" + ("" if device == "cpu" else f"/{device}")
            other = max(0.0, 1.0 - res["grad_share"] - res["env_share"])
            records += [
                {"bench": "learn_time_share_gradient", "backend": tag, "num_uavs": m,
                 "value": 100.0 * res["grad_share"],
                 "unit": f"% of learning wall time in gradient steps ({res['grad_steps']} steps over {m_steps} "
                         f"UAV transitions)"},
                {"bench": "learn_time_share_env", "backend": tag, "num_uavs": m, "value": 100.0 * res["env_share"],
                 "unit": "% of learning wall time in env.step"},
                {"bench": "learn_time_share_other", "backend": tag, "num_uavs": m, "value": 100.0 * other,
                 "unit": "% of learning wall time elsewhere (acting, SB3 loop, replay add)"},
            ]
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
