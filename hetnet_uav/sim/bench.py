"""Simulator benchmark: drone-steps per second (20 Hz control steps x UAVs).

``bench="sim_step"`` times :meth:`QuadSwarm.step` (primitive -> cascaded PID -> physics
substeps -> events), with crashed UAVs respawned, one process, by the wall clock;
``sim_step_cpu`` is the same run divided by the process's CPU time (less sensitive to other
load on the machine; pybullet's work is in-process, so it is counted too). With ``breakdown=True``
the dyn backend's step is also split into its stages (``sim_stage:<stage>``, CPU us/step).
A backend that cannot be built (e.g. gym-pybullet-drones absent) is skipped with a note
on stderr and no record.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable

import numpy as np


def _swarm(backend: str, m: int, overrides: Iterable[str] = ()):
    from hetnet_uav.config import compose
    from hetnet_uav.sim.swarm import QuadSwarm

    cfg = compose([f"physics={backend}", f"scenario.num_uavs={m}", *overrides])
    return QuadSwarm(cfg.physics, cfg.scenario, seed=0)


def _time_swarm(sw, seconds: float, rng: np.random.Generator) -> tuple[float, float]:
    """Drone-steps per second of ``sw.step`` over about ``seconds``: (wall clock, process CPU time)."""
    m = sw.num_uavs
    prims = rng.integers(0, sw.num_primitives, (64, m))
    sw.step(prims[0])  # warm-up (numba loads its cache / compiles here)
    steps, t0, c0 = 0, time.perf_counter(), time.process_time()
    deadline = t0 + seconds
    while True:
        for k in range(20):
            st = sw.step(prims[(steps + k) % 64])
            if st.crashed.any():
                sw.respawn(np.nonzero(st.crashed)[0])
        steps += 20
        now = time.perf_counter()
        if now >= deadline:
            cpu = max(time.process_time() - c0, 1e-9)
            return steps * m / (now - t0), steps * m / cpu


def _breakdown(sw, n: int) -> dict:
    """Mean process CPU time (us) per control step of each stage of the dyn swarm step.

    ``controller``, ``physics`` and ``events`` are the modular calls; ``total`` is the fused
    compiled step that :meth:`QuadSwarm.step` uses (hence less than their sum)."""
    m = sw.num_uavs
    prim = np.ones(m, dtype=np.int64)
    stages = {
        "controller": lambda: sw.command_rpm(prim),
        "physics": lambda: sw.backend.step_unchecked(sw._rpm),
        "events": lambda: sw.events(),
    }
    out = {}
    for name, fn in stages.items():
        fn()
        t0 = time.process_time()
        for _ in range(n):
            fn()
        out[name] = (time.process_time() - t0) / n * 1e6
    t0 = time.process_time()
    for _ in range(n):
        sw.step(prim)
    out["total"] = (time.process_time() - t0) / n * 1e6
    return out


def run(num_uavs=(5, 10, 20, 30), quick: bool = False, backends=("dyn", "pybullet"), seconds: float | None = None,
        breakdown: bool = True, seed: int = 0, scenarios=None, **_ignored) -> list[dict]:
    """Benchmark records ``{"bench", "backend", "num_uavs", "value", "unit"}``.

    :param num_uavs: swarm sizes M
    :param quick: short timing windows (0.3 s instead of 2 s)
    :param backends: physics backends to time (``dyn``, ``pybullet``, ``gpd``)
    :param seconds: timing window per (backend, M), overrides ``quick``
    :param breakdown: also report the dyn step's stages (us/step)
    :param scenarios: ``scenario=`` options (None: the default); the backend column then reads
        ``<backend>, <scenario>`` (M = 10,000 does not fit the congested corridor: ``sparse``)
    """
    if isinstance(num_uavs, int):
        num_uavs = (num_uavs,)
    if isinstance(backends, str):
        backends = (backends,)
    from hetnet_uav.sim.backends import BACKENDS

    unknown = [b for b in backends if b not in BACKENDS]
    if unknown:
        raise ValueError(f"backends: unknown {unknown}; allowed: {', '.join(BACKENDS)}")
    window = float(seconds) if seconds is not None else (0.3 if quick else 2.0)
    records: list[dict] = []
    for sc in (scenarios or (None,)):
        over = () if sc is None else (f"scenario={sc}",)
        for r in _run_backends(num_uavs, backends, window, quick, breakdown, seed, over):
            if sc is not None:
                r["backend"] = f"{r['backend']}, {sc}"
            records.append(r)
    return records


def _run_backends(num_uavs, backends, window, quick, breakdown, seed, overrides) -> list[dict]:
    from hetnet_uav.bench_targets import peak_rss_mb

    records: list[dict] = []
    for backend in backends:
        for m in num_uavs:
            try:
                sw = _swarm(backend, int(m), overrides)
            except (ImportError, RuntimeError, ValueError) as exc:  # optional backend missing: a note, no record
                from hetnet_uav.config import one_line_error

                if "could not place" in str(exc):  # this M does not fit the scenario's airspace
                    print(f"bench sim: skipping M = {m}: {one_line_error(exc)}", file=sys.stderr)
                    continue
                print(f"bench sim: skipping backend {backend!r}: {one_line_error(exc)}", file=sys.stderr)
                break
            try:
                rate, rate_cpu = _time_swarm(sw, window, np.random.default_rng(seed))
                records.append({"bench": "sim_step", "backend": backend, "num_uavs": int(m), "value": rate,
                                "unit": "drone-steps/s"})
                records.append({"bench": "sim_step_cpu", "backend": backend, "num_uavs": int(m), "value": rate_cpu,
                                "unit": "drone-steps/CPU-s"})
                if breakdown and backend == "dyn":
                    n = 500 if quick else 3000
                    for stage, us in _breakdown(sw, n).items():
                        records.append({"bench": f"sim_stage:{stage}", "backend": backend, "num_uavs": int(m),
                                        "value": us, "unit": "CPU-us/step"})
            finally:
                sw.close()
            records.append({"bench": "sim_peak_rss_mb", "backend": backend, "num_uavs": int(m),
                            "value": peak_rss_mb(), "unit": "MB (process peak)"})
    return records


if __name__ == "__main__":  # pragma: no cover
    for r in run(quick="--quick" in sys.argv):
        print(r)
