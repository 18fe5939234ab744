"""``uav-hier bench radio``: UAV-link updates per second of :meth:`ITNTN.step`.

Workload per step: M UAVs cruising at 12 m/s on straight lines (reflected at the airspace
walls), 5 % of them requesting a random node (handover attempts), the rest keeping theirs;
B TBSs + HAPS, default Table I radio config (fading and LoS chain on). Trajectories and
requests are generated before timing. Target: >= 200,000 UAV-steps/s at M = 30, B = 4.
"""

from __future__ import annotations

import re
import time
from typing import Iterable

import numpy as np
from omegaconf import OmegaConf

from hetnet_uav.config import compose

from .network import ITNTN

_BUFFER_STEPS = 256


def _workload(cfg, num_uavs: int, steps: int, num_nodes: int, seed: int):
    """Positions ``(T, M, 3)`` and requests ``(T, M)`` for ``T = min(steps, 256)`` steps."""
    rng = np.random.default_rng(seed)
    size = np.array(cfg.scenario.airspace_size_m, dtype=float)
    t_count = min(steps, _BUFFER_STEPS)
    pos = rng.uniform([0.0, 0.0, 50.0], [size[0], size[1], 250.0], (num_uavs, 3))
    heading = rng.uniform(0, 2 * np.pi, num_uavs)
    vel = 12.0 * np.column_stack([np.cos(heading), np.sin(heading), rng.uniform(-0.1, 0.1, num_uavs)])
    dt = float(cfg.physics.dt_s)
    out = np.empty((t_count, num_uavs, 3))
    for t in range(t_count):  # workload generation, not timed
        pos = pos + vel * dt
        hit = (pos < 0) | (pos > size)
        vel = np.where(hit, -vel, vel)
        pos = np.clip(pos, 0, size)
        out[t] = pos
    req = np.where(rng.random((t_count, num_uavs)) < 0.05, rng.integers(0, num_nodes, (t_count, num_uavs)), -1)
    return out, req


def _make(cfg, num_uavs: int, backend: str, seed: int) -> ITNTN:
    radio = OmegaConf.merge(cfg.radio, {"use_numba": backend == "numba"})
    scenario = OmegaConf.merge(cfg.scenario, {"num_uavs": int(num_uavs)})
    return ITNTN(radio, scenario, float(cfg.physics.dt_s), seed=seed)


def measure(cfg, num_uavs: int, backend: str, steps: int, repeats: int = 3, seed: int = 0) -> tuple[float, float]:
    """Best-of-``repeats`` (wall-clock, process CPU) seconds per :meth:`ITNTN.step` call.

    CPU time is less sensitive to other jobs sharing the cores than wall-clock time.
    """
    net = _make(cfg, num_uavs, backend, seed)
    pos, req = _workload(cfg, num_uavs, steps, net.num_nodes, seed)
    t_count = len(pos)
    net.reset(pos[0])
    for t in range(min(50, t_count)):  # warm-up (JIT already compiled at import/cached)
        net.step(pos[t], req[t])
    best_wall = best_cpu = float("inf")
    for _ in range(repeats):
        net.reset(pos[0])
        start, start_cpu = time.perf_counter(), time.process_time()
        for i in range(steps):
            net.step(pos[i % t_count], req[i % t_count])
        best_wall = min(best_wall, (time.perf_counter() - start) / steps)
        best_cpu = min(best_cpu, (time.process_time() - start_cpu) / steps)
    return best_wall, best_cpu


def breakdown(cfg, num_uavs: int = 30, backend: str = "numba", steps: int = 2000, seed: int = 0) -> dict:
    """Microseconds per step spent in each part of :meth:`ITNTN.step` (cProfile, own time).

    Profiling adds overhead per Python call, so the parts sum to more than the plain step.
    """
    import cProfile
    import pstats

    net = _make(cfg, num_uavs, backend, seed)
    pos, req = _workload(cfg, num_uavs, steps, net.num_nodes, seed)
    net.reset(pos[0])
    for t in range(50):
        net.step(pos[t % len(pos)], req[t % len(pos)])
    prof = cProfile.Profile()
    prof.enable()
    for i in range(steps):
        net.step(pos[i % len(pos)], req[i % len(pos)])
    prof.disable()
    stats = pstats.Stats(prof).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    parts: dict[str, float] = {}
    for (path, _line, name), (_cc, _nc, tottime, _ct, _callers) in stats.items():
        if "hetnet_uav/radio" in path.replace("\\", "/"):
            key = name
        elif name.startswith("<"):  # C function: "<method 'reduce' of 'numpy.ufunc' objects>", "<built-in ...>"
            quoted = re.findall(r"'([^']+)'", name)
            key = "C: " + (".".join(reversed(quoted)) if quoted else name.strip("<>").split()[-1])
        else:
            key = "numpy Python wrappers"
        parts[key] = parts.get(key, 0.0) + tottime * 1e6 / steps
    return dict(sorted(parts.items(), key=lambda kv: -kv[1]))


def run(num_uavs: Iterable[int] = (5, 10, 20, 30), quick: bool = False, num_tbs: int = 4,
        backends: Iterable[str] = ("numba", "numpy"), steps: int | None = None, seed: int = 0,
        profile: bool = False) -> list[dict]:
    """UAV-link updates per second for each M and backend.

    :param num_uavs: UAV counts M
    :param quick: 400 steps instead of 4000 per repeat
    :param num_tbs: B (default 4, Table I)
    :param backends: ``numba`` (compiled kernels, default) and/or ``numpy`` (reference)
    :param steps: steps per timed repeat (overrides ``quick``)
    :param profile: also return per-part ``us/step`` records (cProfile own time) at the largest M
    :return: records ``{"bench", "backend", "num_uavs", "value", "unit"}``
    """
    if isinstance(num_uavs, int):
        num_uavs = (num_uavs,)
    for b in backends:
        if b not in ("numba", "numpy"):
            raise ValueError(f"radio bench: backend {b!r} is not allowed; allowed: 'numba', 'numpy'")
    cfg = compose([f"scenario.num_tbs={int(num_tbs)}"])
    steps = int(steps or (400 if quick else 4000))
    records = []
    for backend in backends:
        for m in num_uavs:
            sec, cpu = measure(cfg, int(m), backend, steps, repeats=2 if quick else 3, seed=seed)
            records.append({"bench": "radio_step", "backend": backend, "num_uavs": int(m),
                            "value": int(m) / sec, "unit": "UAV-steps/s"})
            records.append({"bench": "radio_step_cpu", "backend": backend, "num_uavs": int(m),
                            "value": int(m) / cpu, "unit": "UAV-steps/CPU-s"})
            records.append({"bench": "radio_step_latency", "backend": backend, "num_uavs": int(m),
                            "value": sec * 1e6, "unit": "us/step"})
        if profile:
            m = max(int(x) for x in num_uavs)
            for part, us in breakdown(cfg, m, backend, steps=min(steps, 2000), seed=seed).items():
                records.append({"bench": f"radio_profile:{part}", "backend": backend, "num_uavs": m,
                                "value": us, "unit": "us/step (profiled)"})
    return records


if __name__ == "__main__":  # pragma: no cover
    for r in run(profile=True):
        print(r)
