"""Benchmarks of the cognitive layer (``uav-hier bench llm``).

- ``cognition_overhead`` (backend ``rule``): wall time the wrapper spends per control step
  outside ``env.step`` (semantics, memory, prompts, rule answers, parsing, transcript,
  scheduler), as a percentage of the env step itself; targets <= 10 % at M = 30 and
  <= 15 % at M = 1000 (``threshold``). Policy: uniformly random motion primitives (seeded),
  each UAV requesting its current serving node (uniform random nodes would hand over nearly
  every step and put every link in Hand-over); both ``trigger=threshold`` (default) and
  ``trigger=always`` (every UAV every T_LLM, the worst case). The transcript is written to
  a temporary run directory, as in a run. At M = 1000 in the dense corridor nearly every UAV
  is in a Warning zone, so ``threshold`` prompts ~all of them every tick: ~1000 calls per
  T_LLM, which go out, resolve and are recorded as one batch (:mod:`.scheduler`); the cost
  is then ~10–14 µs of Python per call on this host (prompt body, rule answer, transcript
  line with its SHA-256, bookkeeping) plus the per-tick array work (docs/modeling/cognition.md,
  "Benchmark").
- ``sim_speed`` (backend ``openai``): simulated seconds per wall-clock second against a
  local OpenAI-compatible server (started here) that answers after ``server_latency_s``
  (0.6 s), with ``trigger=always`` so all M UAVs prompt every T_LLM = 1 s, modeled latency
  and ``on_late=wait``. With concurrent calls one tick costs about one server latency.
"""

from __future__ import annotations

import tempfile
import time
from typing import Iterable

import numpy as np


def _build(num_uavs: int, overrides: Iterable[str], seed: int = 0):
    from hetnet_uav.config import compose
    from hetnet_uav.env.core import SwarmEnv

    from . import wrap_env

    cfg = compose([f"scenario.num_uavs={num_uavs}", "method=hier_llm", *overrides])
    env = SwarmEnv(cfg)
    return env, cfg, wrap_env


def overhead(num_uavs: int, steps: int, trigger: str, seed: int = 0, repeats: int = 3) -> dict:
    """Cognition wall time per step vs env step time (rule backend); the repeat with the
    smallest share is reported (other processes on a shared machine only add noise)."""
    runs = [_overhead_once(num_uavs, steps, trigger, seed + r) for r in range(repeats)]
    return min(runs, key=lambda r: r["percent"])


def _overhead_once(num_uavs: int, steps: int, trigger: str, seed: int) -> dict:
    env, cfg, wrap_env = _build(num_uavs, [f"cognition.trigger={trigger}"], seed)
    with tempfile.TemporaryDirectory() as d:
        w = wrap_env(env, cfg, d)
        w.reset(seed=seed)
        rng = np.random.default_rng(seed)
        prims = rng.integers(0, env.num_primitives, size=(steps + 20, num_uavs))
        for p in prims[:20]:  # warm-up (numba, caches)
            w.step(env.join_action(p, env.serving))
        w.cognition_wall_s = 0.0
        t0 = time.perf_counter()
        for p in prims[20:]:
            w.step(env.join_action(p, env.serving))
        total = time.perf_counter() - t0
        cog = w.cognition_wall_s
        calls = w.stats()["edge_calls"]
        w.close()
    env_step = (total - cog) / steps
    return {
        "cog_us_per_step": cog / steps * 1e6,
        "env_us_per_step": env_step * 1e6,
        "percent": 100.0 * cog / max(total - cog, 1e-12),
        "edge_calls": calls,
    }


def sim_speed(num_uavs: int, sim_seconds: float, server_latency_s: float = 0.6, seed: int = 0) -> dict:
    """Simulated seconds per wall second against a local server with injected latency."""
    from .testing_server import FakeChatServer

    with FakeChatServer(latency_s=server_latency_s) as server:
        over = [
            "llm=openai",
            f"llm.edge.base_url={server.base_url}",
            f"llm.haps.base_url={server.base_url}",
            "cognition.trigger=always",
            "llm.edge.timeout_s=30",
            f"llm.edge.max_concurrency={max(32, num_uavs)}",
        ]
        env, cfg, wrap_env = _build(num_uavs, over, seed)
        w = wrap_env(env, cfg, None)
        w.reset(seed=seed)
        steps = int(round(sim_seconds / env.dt_s))
        warm = int(round(float(cfg.cognition.t_llm_s) / env.dt_s))  # first tick: connections, imports
        rng = np.random.default_rng(seed)
        prims = rng.integers(0, env.num_primitives, size=(warm + steps, num_uavs))
        for p in prims[:warm]:
            w.step(env.join_action(p, env.serving))
        wait0 = w.stats()["wait_wall_s"]
        t0 = time.perf_counter()
        for p in prims[warm:]:
            w.step(env.join_action(p, env.serving))
        wall = time.perf_counter() - t0
        st = w.stats()
        w.close()
    return {
        "sim_s_per_wall_s": steps * env.dt_s / wall,
        "wall_s": wall,
        "calls": st["edge_calls"],
        "failures": st["edge_failures"],
        "wait_wall_s": st["wait_wall_s"] - wait0,
        "max_in_flight": server.max_in_flight,
    }


def _rec(bench: str, backend: str, m: int, value: float, unit: str) -> dict:
    return {"bench": bench, "backend": backend, "num_uavs": m, "value": float(value), "unit": unit}


def run(num_uavs=(30,), quick: bool = False, server_latency_s: float = 0.6, sim_speed_max_uavs: int = 100,
        **options) -> list[dict]:
    """Records ``{"bench", "backend", "num_uavs", "value", "unit"}`` (see module doc).

    :param sim_speed_max_uavs: ``sim_speed`` runs only up to this M (above it, M requests
        per simulated second to the in-process test server measure the server, not the wrapper).
    """
    sizes = [num_uavs] if isinstance(num_uavs, int) else list(num_uavs)
    steps = 200 if quick else 600
    sim_s = 3.0 if quick else 10.0
    out = []
    for m in sizes:
        for trig in ("threshold", "always"):
            r = overhead(m, steps, trig)
            out.append(_rec(f"cognition_overhead_{trig}", "rule", m, r["percent"], "% of env step"))
            out.append(_rec(f"cognition_us_per_step_{trig}", "rule", m, r["cog_us_per_step"], "us/step"))
            out.append(_rec(f"env_us_per_step_{trig}", "rule", m, r["env_us_per_step"], "us/step"))
        if m > sim_speed_max_uavs:
            continue
        s = sim_speed(m, sim_s, server_latency_s)
        out.append(_rec("sim_speed", "openai", m, s["sim_s_per_wall_s"],
                        f"sim s / wall s (server latency {server_latency_s} s)"))
        out.append(_rec("max_in_flight", "openai", m, s["max_in_flight"], "requests in flight at the server"))
    return out


if __name__ == "__main__":  # pragma: no cover
    for rec in run(quick=True):
        print(rec)
