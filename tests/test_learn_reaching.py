"""The learned DDQN policy does the task: it reaches its target far more often than random.

A small corridor scenario that fits CI: M = 5 UAVs, B = 2 TBSs (15 actions), 40-80 m missions
along a 20 m x 20 m corridor, T_max = 20 s, 100 000 UAV transitions, net [64, 64], lr 1e-3,
one gradient step per 5 UAV transitions. Both policies fly the same evaluation seeds
(2 x 40 s windows). The margin is on the fraction of flights that reach their target
(10 m radius): greedy >= random + 0.4 (random reaches ~0: it never travels 40 m straight).
Measured with the separation shield on (its default then): greedy 0.60 / 0.65 on seeds 0 / 1;
at 60 000 transitions it was 0.35-0.5, too close to the margin.

The observation is pinned to the one this test was calibrated on: without
``env.observation.target_boundary`` and the motion branch (the DDQN family's defaults).
The default learner, every feature on and no shield, is trained by ``test_learn_safety.py``
(reaching and keeping apart in a dense corridor); here it reached 0.30 on seed 0, under the margin. With it this small net ([64, 64], 10^5 transitions) reached 0.20 / 0.45 / 0.60
on seeds 0 / 1 / 2 against 0.55 / 0.40 on seeds 0 / 2 without (the same day; seed 1: 0.65
earlier; docs/modeling/learn.md); the feature is
measured where it was chosen, at train=quick and train=paper.

The same training on the paper-literal reward (env=paper_literal: exp(-d) in metres, WR in
raw Mbps, no shaping) must *fail* the margin: that is the reward the learners could not learn
from (strict xfail, so the test breaks if the literal reward ever passes it).
"""

from __future__ import annotations

import pandas as pd
import pytest

from hetnet_uav.config import compose
from hetnet_uav.env.core import SwarmEnv
from hetnet_uav.experiment.runner import run_experiment
from hetnet_uav.learn.evaluate import random_act, rollout

SCENARIO = [
    "scenario.num_uavs=5", "scenario.num_tbs=2", "scenario.min_mission_distance_m=40",
    "scenario.max_mission_distance_m=80", "scenario.corridor_width_m=20", "scenario.min_altitude_m=110",
    "scenario.max_altitude_m=130", "scenario.t_max_s=20",
]
BUDGET = [
    "train=smoke", "train.total_uav_steps=100000", "train.checkpoint_every_uav_steps=1000000",
    "train.eval_seeds=[1000,1001]", "train.eval_duration_s=40", "train.progress=none", "train.tensorboard=false",
    "learner.learning_rate=1e-3", "learner.learning_starts=1000", "learner.buffer_size=100000",
    "learner.batch_size=64", "learner.net_arch=[64,64]", "learner.train_freq=1",
    "learner.uav_transitions_per_gradient_step=5", "learner.target_update_interval=250",
    # the deployed running average over the last quarter of the budget, as quick's 250k of 10^6
    "learner.deploy_average_uav_steps=25000",
    "env.observation.target_boundary=false", "learner.motion_features=[]",
]
REACH_MARGIN = 0.4


def _reached(cfg, tmp_path, name) -> tuple[float, float]:
    run_experiment(cfg, tmp_path / name)
    greedy = pd.read_csv(tmp_path / name / "eval.csv")
    env = SwarmEnv(cfg)
    n_steps = round(cfg.train.eval_duration_s / cfg.physics.dt_s)
    rows = []
    for seed in cfg.train.eval_seeds:
        rows += rollout(env, random_act(env.n_actions, seed), seed, n_steps)
    assert len(greedy) > 0 and rows
    return float(greedy.reached_target.mean()), float(pd.DataFrame(rows).reached_target.mean())


def check_ddqn_reaches_targets(tmp_path, reward: str) -> None:
    """Train on ``env=<reward>`` and assert the margin (the paper-literal twin lives in
    ``test_learn_reaching_literal.py``, so that ``--dist loadfile`` runs the two in parallel)."""
    cfg = compose(SCENARIO + BUDGET + ["method=ddqn", "seed=0", f"env={reward}"])
    greedy, rand = _reached(cfg, tmp_path, reward)
    assert greedy >= rand + REACH_MARGIN, f"{reward}: greedy reached {greedy:.2f} of flights, random {rand:.2f}"


@pytest.mark.slow
def test_ddqn_reaches_targets(tmp_path):
    check_ddqn_reaches_targets(tmp_path, "default")
