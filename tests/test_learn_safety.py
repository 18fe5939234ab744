"""Collision avoidance is learned: the default DDQN (no shield, no feature pinned off) reaches its
targets far more often than random and collides on far fewer flights than the naive
go-to-target controller, in a corridor where the naive controller collides on a third of them.

Scenario (CI-sized, dense): M = 8 UAVs, B = 2, 40-80 m missions in both directions along a 10 m
wide corridor at 118-122 m, T_max = 20 s. The references fly the same evaluation seeds
(2 x 40 s): scripted_naive collides on ~0.38 of its flights, scripted on none (reached 0.78),
random reaches none. Budget: 150 000 UAV transitions with a test-sized learner (net [64, 64],
lr 1e-3, one gradient step per 8 UAV transitions); every observation group and reward term is the
default one.
"""

from __future__ import annotations

import pandas as pd
import pytest

from hetnet_uav.config import compose
from hetnet_uav.experiment.runner import run_experiment

SCENARIO = [
    "scenario.num_uavs=8", "scenario.num_tbs=2", "scenario.min_mission_distance_m=40",
    "scenario.max_mission_distance_m=80", "scenario.corridor_width_m=10", "scenario.edge_margin_m=2",
    "scenario.min_altitude_m=118", "scenario.max_altitude_m=122", "scenario.t_max_s=20",
]
EVAL = ["train=smoke", "train.eval_seeds=[1000,1001]", "train.eval_duration_s=40", "train.progress=none",
        "train.tensorboard=false", "train.checkpoint_every_uav_steps=1000000"]
BUDGET = [
    "train.total_uav_steps=150000", "learner.learning_rate=1e-3", "learner.learning_starts=2000",
    "learner.buffer_size=150000", "learner.batch_size=64", "learner.net_arch=[64,64]",
    "learner.train_freq=1", "learner.uav_transitions_per_gradient_step=8", "learner.target_update_interval=250",
    # the deployed running average over the last quarter of the budget, as quick's 250k of 10^6
    "learner.deploy_average_uav_steps=37500",
]
REACH_MARGIN = 0.3  # greedy reached >= random (0) + this
COLLISION_FACTOR = 0.5  # greedy collisions per flight <= this x scripted_naive's


def _eval(tmp_path, name, overrides) -> pd.DataFrame:
    cfg = compose(SCENARIO + EVAL + overrides + ["seed=0"])
    run_experiment(cfg, tmp_path / name)
    return pd.read_csv(tmp_path / name / "eval.csv")


@pytest.mark.slow
def test_default_ddqn_keeps_apart_and_reaches(tmp_path):
    naive = _eval(tmp_path, "naive", ["method=scripted_naive"])
    rand = _eval(tmp_path, "random", ["method=random"])
    cfg_check = compose(SCENARIO + EVAL + BUDGET + ["method=ddqn"])
    assert not cfg_check.learner.shield.enabled and cfg_check.env.observation.primitive_clearance
    greedy = _eval(tmp_path, "ddqn", BUDGET + ["method=ddqn"])
    g_reach, r_reach = greedy.reached_target.mean(), rand.reached_target.mean()
    g_coll, n_coll = greedy.collision.mean(), naive.collision.mean()
    msg = (f"ddqn reached {g_reach:.2f} (random {r_reach:.2f}), collided on {g_coll:.2f} of flights "
           f"(scripted_naive {n_coll:.2f})")
    print(msg)
    assert n_coll >= 0.2, "scenario: the naive controller must collide here; " + msg
    assert g_reach >= r_reach + REACH_MARGIN, msg
    assert g_coll <= COLLISION_FACTOR * n_coll, msg
