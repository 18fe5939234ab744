"""Benchmark: full environment steps (physics + radio + observations + rewards) in UAV-steps/s.

``run()`` returns records ``{"bench", "backend", "num_uavs", "value", "unit"}``:

- ``env_step``: UAV-steps per (wall-clock) second of :meth:`SwarmEnv.step` under uniformly
  random hybrid actions (handovers, crashes and respawns included), after a warm-up (JIT);
- ``env_step_cpu``: the same per CPU second of this process (robust to other load);
- ``env_step_sim_us`` / ``env_step_radio_us`` / ``env_step_env_us``: where the time of one
  vector step goes (swarm step + respawn, radio step + reset_uavs, the rest: override,
  observations, rewards, metrics), in microseconds per vector step;
- ``env_peak_rss_mb``: the process's peak resident set size after this M [MB]
  (``getrusage``; a peak, so with M ascending it is the figure of the largest M so far);
- ``env_step_cpu_best`` (when several M are asked): UAV-steps per CPU second of the fastest of
  ``windows`` short windows per M, the M taking turns window by window. A shared host's speed
  drifts by tens of percent within a minute, so the M measured one after the other in the
  pass above can be compared only roughly; taking turns gives every M the same fast and slow
  phases, and the best window is each M's figure on the quiet host. The flat-cost target
  (M = 3000 against M = 300) reads these.

``scenarios`` (``--scenarios``) runs every M in each ``scenario=`` option (the backend
column then reads ``dyn, <scenario>``): the congested corridor takes about 5,800 UAVs at
d_safe = 5 m, so M = 10,000 needs ``sparse``.

``profile=True`` additionally prints a pyinstrument profile of the largest M.
"""

from __future__ import annotations

import time

import numpy as np


class _Timed:
    """Proxy that adds the wall time of selected method calls to ``seconds``."""

    def __init__(self, obj, methods):
        self._obj, self._methods, self.seconds = obj, set(methods), 0.0

    def __getattr__(self, name):
        attr = getattr(self._obj, name)
        if name not in self._methods:
            return attr

        def timed(*a, **k):
            t = time.perf_counter()
            try:
                return attr(*a, **k)
            finally:
                self.seconds += time.perf_counter() - t

        return timed


def _make_env(num_uavs: int, num_tbs: int, backend: str, overrides=()):
    from hetnet_uav.config import compose
    from hetnet_uav.env.core import SwarmEnv

    cfg = compose([f"scenario.num_uavs={num_uavs}", f"scenario.num_tbs={num_tbs}", f"physics={backend}",
                   *overrides])
    return SwarmEnv(cfg)


def run(num_uavs=(5, 10, 20, 30), quick: bool = False, num_tbs: int = 4, backend: str = "dyn",
        steps: int | None = None, profile: bool = False, overrides=(), scenarios=None, **_ignored) -> list[dict]:
    """Time ``steps`` vector steps for every M in ``num_uavs`` (quick: fewer steps).

    :param num_tbs: B. :param backend: physics backend. :param overrides: extra config overrides.
    :param scenarios: ``scenario=`` options to run (None: the default scenario only).
    """
    if isinstance(num_uavs, int):
        num_uavs = (num_uavs,)
    records = []
    for sc in (scenarios or (None,)):
        label = backend if sc is None else f"{backend}, {sc}"
        extra = tuple(overrides) + (() if sc is None else (f"scenario={sc}",))
        records += _run_scenario(num_uavs, quick, num_tbs, backend, steps, extra, label)
        if len(set(int(m) for m in num_uavs)) > 1:
            records += _interleaved(num_uavs, quick, num_tbs, backend, steps, extra, label)
    if profile:
        _profile(int(max(num_uavs)), num_tbs, backend, steps or (200 if quick else 2000), overrides)
    return records


def _run_scenario(num_uavs, quick, num_tbs, backend, steps, overrides, label) -> list[dict]:
    from hetnet_uav.bench_targets import peak_rss_mb

    n_steps = steps or (200 if quick else 2000)
    records = []
    for m in num_uavs:
        env = _make_env(int(m), num_tbs, backend, overrides)
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        actions = rng.integers(0, env.n_actions, (n_steps + 50, int(m)))
        for a in actions[:50]:  # warm-up: numba compilation, caches
            env.step(a)
        t0, c0 = time.perf_counter(), time.process_time()
        for a in actions[50:]:
            env.step(a)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        # second pass with timing proxies (their own overhead lands in the env share)
        n_split = max(n_steps // 2, 1)
        sim = _Timed(env.swarm, ("step", "respawn"))
        net = _Timed(env.network, ("step", "reset_uavs", "set_override"))
        env.swarm, env.network = sim, net
        t1 = time.perf_counter()
        for a in actions[50:50 + n_split]:
            env.step(a)
        wall_split = time.perf_counter() - t1
        env.swarm, env.network = sim._obj, net._obj
        per_step_us = 1e6 * wall_split / n_split
        sim_us, radio_us = 1e6 * sim.seconds / n_split, 1e6 * net.seconds / n_split
        base = {"backend": label, "num_uavs": int(m)}
        records += [
            {"bench": "env_step", **base, "value": n_steps * int(m) / wall, "unit": "UAV-steps/s"},
            {"bench": "env_step_cpu", **base, "value": n_steps * int(m) / max(cpu, 1e-9), "unit": "UAV-steps/CPU-s"},
            {"bench": "env_step_sim_us", **base, "value": sim_us, "unit": "us/vector-step"},
            {"bench": "env_step_radio_us", **base, "value": radio_us, "unit": "us/vector-step"},
            {"bench": "env_step_env_us", **base, "value": per_step_us - sim_us - radio_us, "unit": "us/vector-step"},
        ]
        env.close()
        records.append({"bench": "env_peak_rss_mb", **base, "value": peak_rss_mb(), "unit": "MB (process peak)"})
    return records


def _interleaved(num_uavs, quick, num_tbs, backend, steps, overrides, label, windows: int = 5) -> list[dict]:
    """``env_step_cpu_best`` per M: the best of ``windows`` windows, the M taking turns (module doc)."""
    n_win = max((steps or (200 if quick else 2000)) // windows, 1)
    sizes = sorted(set(int(m) for m in num_uavs))
    envs, actions = {}, {}
    for m in sizes:
        env = _make_env(m, num_tbs, backend, overrides)
        env.reset(seed=1)
        acts = np.random.default_rng(1).integers(0, env.n_actions, (50 + windows * n_win, m))
        for a in acts[:50]:  # warm-up
            env.step(a)
        envs[m], actions[m] = env, acts[50:]
    best = dict.fromkeys(sizes, 0.0)
    for w in range(windows):
        for m in sizes:
            env = envs[m]
            c0 = time.process_time()
            for a in actions[m][w * n_win:(w + 1) * n_win]:
                env.step(a)
            best[m] = max(best[m], n_win * m / max(time.process_time() - c0, 1e-9))
    for env in envs.values():
        env.close()
    unit = f"UAV-steps/CPU-s (best of {windows} interleaved windows of {n_win} steps)"
    return [{"bench": "env_step_cpu_best", "backend": label, "num_uavs": m, "value": best[m], "unit": unit}
            for m in sizes]


def _profile(m: int, num_tbs: int, backend: str, n_steps: int, overrides=()) -> None:
    from pyinstrument import Profiler

    env = _make_env(m, num_tbs, backend, overrides)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, env.n_actions, (n_steps + 50, m))
    for a in actions[:50]:
        env.step(a)
    prof = Profiler(interval=0.0002)
    prof.start()
    for a in actions[50:]:
        env.step(a)
    prof.stop()
    print(prof.output_text(unicode=False, color=False, show_all=False))


if __name__ == "__main__":  # pragma: no cover
    for r in run():
        print(r)
