"""``uav-hier bench references``: what the reference policies achieve, by swarm size and scenario.

For every scenario (``default``: the congested corridor; ``sparse``), M and reference policy
(``scripted``, ``scripted_naive``, ``hover_best_node``, ``random``) it rolls the policy out on
the evaluation seeds of ``train=quick`` (one flight row per flight that starts in the window,
as ``eval.csv``) and prints per-flight means: reached target, collision, survival, transport
reward, comm reward, HO probability and the scalar return Σ α·r. These are the numbers every
learned method is read against (README, docs/modeling/learn.md).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

METRICS = (
    ("reached", "reached_target", "fraction of flights"),
    ("collision", "collision", "fraction of flights"),
    ("survival", "survival_steps", "steps"),
    ("transport", "transport_reward", "sum R_tran per flight"),
    ("comm", "comm_reward", "Mbps"),
    ("ho_prob", "ho_prob", "1/step"),
    ("return", "scalar_return", "sum alpha.r per flight"),
    ("over_quota", "over_quota_frac", "fraction of steps on a node above its quota"),
)

#: label -> overrides of the reference methods
REFERENCES = {
    "scripted": ["method=scripted"],
    "scripted_naive": ["method=scripted", "method.avoid_neighbours=false"],
    "hover_best_node": ["method=hover_best_node"],
    "random": ["method=random"],
}


def evaluate_references(overrides: Sequence[str] = (), references: Sequence[str] = tuple(REFERENCES),
                        seeds: Sequence[int] | None = None, duration_s: float | None = None) -> dict[str, list[dict]]:
    """Flight rows of each reference policy on ``overrides`` (the scenario): ``{label: rows}``."""
    from hetnet_uav.config import compose
    from hetnet_uav.env.core import SwarmEnv

    from .evaluate import rollout
    from .reference import make_reference_policy

    out: dict[str, list[dict]] = {}
    for label in references:
        cfg = compose([*REFERENCES[label], *overrides])
        eval_seeds = list(cfg.train.eval_seeds) if seeds is None else list(seeds)
        window_s = float(cfg.train.eval_duration_s) if duration_s is None else float(duration_s)
        rows: list[dict] = []
        for seed in eval_seeds:
            env = SwarmEnv(cfg)
            policy = make_reference_policy(env, cfg.method, seed=int(seed))
            rows += rollout(env, policy, int(seed), max(1, int(round(window_s / env.dt_s))))
            env.close()
        out[label] = rows
    return out


def summarize(rows: list[dict]) -> dict[str, float]:
    """Per-flight means of :data:`METRICS` (NaN without rows)."""
    return {short: float(np.mean([r.get(key, np.nan) for r in rows])) if rows else float("nan") for short, key, _ in METRICS}


def run(num_uavs: Sequence[int] = (5, 10, 20, 30), scenarios: Sequence[str] = ("default", "sparse"),
        quick: bool = False) -> list[dict]:
    """Records ``{"bench", "backend" (scenario), "num_uavs", "value", "unit"}``, one per metric,
    reference, scenario and M. ``quick``: M = 20, the default scenario, one seed."""
    if quick:
        num_uavs, scenarios = (20,), ("default",)
    if isinstance(num_uavs, int):
        num_uavs = (num_uavs,)
    records = []
    for scenario in scenarios:
        for m in num_uavs:
            overrides = [f"scenario={scenario}", f"scenario.num_uavs={int(m)}"]
            seeds = [1000] if quick else None
            for label, rows in evaluate_references(overrides, seeds=seeds).items():
                stats = summarize(rows)
                for short, _, unit in METRICS:
                    records.append({"bench": f"{label} {short}", "backend": scenario, "num_uavs": int(m),
                                    "value": stats[short], "unit": unit, "flights": len(rows)})
    return records
