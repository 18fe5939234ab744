"""Evaluation rollouts record every flight that starts in the window, and only those."""

import numpy as np

from hetnet_uav.config import compose
from hetnet_uav.env.core import SwarmEnv
from hetnet_uav.learn.evaluate import rollout


def _hover_env(num_uavs: int, t_max_s: float) -> SwarmEnv:
    cfg = compose([f"scenario.num_uavs={num_uavs}", "scenario.num_tbs=0", f"scenario.t_max_s={t_max_s}",
                   "radio.channel.fading=false"])
    return SwarmEnv(cfg)


def test_flights_outliving_the_window_are_recorded_and_later_ones_are_not():
    env = _hover_env(3, t_max_s=2.0)  # T_max = 2 s = 40 control steps
    hover = env.primitive_names.index("hover") if hasattr(env, "primitive_names") else 0
    act = lambda obs: env.join_action(np.full(env.num_uavs, hover), np.full(env.num_uavs, env.num_nodes - 1))
    # Window of 30 steps (1.5 s): the three initial flights end by truncation at step 40, after
    # the window; the replacements that spawn at step 40 started after it and must not appear.
    rows = rollout(env, act, seed=3, num_steps=30)
    assert sorted(int(r["uav"]) for r in rows) == [0, 1, 2]
    assert all(int(r["survival_steps"]) == 40 and int(r["truncated"]) == 1 for r in rows)
    assert all(int(r["global_step"]) == 40 for r in rows)


def test_window_longer_than_t_max_records_the_replacements_that_start_inside_it():
    env = _hover_env(2, t_max_s=1.0)  # 20 steps per flight
    hover = env.primitive_names.index("hover") if hasattr(env, "primitive_names") else 0
    act = lambda obs: env.join_action(np.full(env.num_uavs, hover), np.full(env.num_uavs, env.num_nodes - 1))
    # Window 30 steps: flights starting at 0 and at 20 are inside it (2 per slot); the ones
    # starting at 40 are not. The second generation ends at step 40.
    rows = rollout(env, act, seed=4, num_steps=30)
    assert len(rows) == 4
    assert sorted(int(r["global_step"]) for r in rows) == [20, 20, 40, 40]


def test_motion_dither_keeps_the_node_and_randomizes_only_the_primitive():
    import numpy as np

    from hetnet_uav.learn.evaluate import motion_dither_act

    num_p, num_n = 7, 5
    base = np.array([1 * num_n + 4, 3 * num_n + 0, 0 * num_n + 2] * 100)  # (primitive, node) pairs
    same = motion_dither_act(lambda obs: base, 0.0, num_p, num_n)(np.zeros((300, 1)))
    assert np.array_equal(same, base)
    out = motion_dither_act(lambda obs: base, 1.0, num_p, num_n, seed=3)(np.zeros((300, 1)))
    assert np.array_equal(out % num_n, base % num_n)  # every node request kept
    assert set(np.unique(out // num_n)) == set(range(num_p))  # primitives drawn from all 7
    part = motion_dither_act(lambda obs: base, 0.1, num_p, num_n, seed=3)(np.zeros((300, 1)))
    changed = (part // num_n != base // num_n).mean()
    assert 0.02 < changed < 0.2  # ~0.1 x 6/7 of the primitives differ
