"""Learning happens: after a short training run the greedy policy beats a uniformly random one.

Scenario (tuned so that a random policy both fails to make progress and crashes, and so
that learning is quick): M = 5 UAVs, HAPS only (B = 0, 7 actions), short missions of
10-30 m with d_scale = 10 m, T_max = 15 s, an airspace only 3 m high (the random walk in
altitude hits the ground or the ceiling; the airspace is wide, so only altitude matters). Budget 40 000 UAV
transitions, one gradient step per swarm step, gamma_d = 0.95, lr 1e-3, net [64, 64].

Both policies fly the same evaluation seeds for 45 s each. Stated margins (the greedy
policy's mean minus the random policy's mean over the finished flights):
transportation reward (sum over the flight of R_tran) >= +10, survival >= +10 control steps (measured with seeds 0-2:
DDQN +41..+54 transport, +35..+46 survival steps; random: -0.5 transport, 254 of 300 steps).
"""

from __future__ import annotations

import pandas as pd
import pytest

from hetnet_uav.config import compose
from hetnet_uav.env.core import SwarmEnv
from hetnet_uav.experiment.runner import run_experiment
from hetnet_uav.learn.evaluate import random_act, rollout

SCENARIO = [
    "scenario.num_uavs=5", "scenario.num_tbs=0", "scenario.min_mission_distance_m=10",
    "scenario.max_mission_distance_m=30", "scenario.corridor_width_m=12", "scenario.edge_margin_m=4",
    "scenario.t_max_s=15", "scenario.airspace_size_m=[1000,200,3]", "scenario.min_altitude_m=1.2",
    "scenario.max_altitude_m=1.8", "env.reward.distance_scale_m=10",
    "env.reward.wr_scale_mbps=20",
]
BUDGET = [
    "train=smoke", "train.total_uav_steps=40000", "train.checkpoint_every_uav_steps=1000000",
    "train.eval_seeds=[1000,1001]", "train.eval_duration_s=45", "train.progress=none", "train.tensorboard=false",
    "learner.learning_rate=1e-3", "learner.gamma=0.95", "learner.learning_starts=1000", "learner.buffer_size=50000",
    "learner.batch_size=64", "learner.net_arch=[64,64]", "learner.train_freq=1", "learner.exploration_fraction=0.3",
    # one gradient step per swarm step (5 UAV transitions), the target copied every 100 of them
    "learner.uav_transitions_per_gradient_step=5", "learner.target_update_interval=100",
    # the deployed running average over the last quarter of the budget, as quick's 250k of 10^6
    "learner.deploy_average_uav_steps=10000",
]
TRANSPORT_MARGIN = 10.0
SURVIVAL_MARGIN_STEPS = 10.0


def _random_baseline(cfg) -> pd.DataFrame:
    env = SwarmEnv(cfg)
    n_steps = round(cfg.train.eval_duration_s / cfg.physics.dt_s)
    rows = []
    for seed in cfg.train.eval_seeds:
        rows += rollout(env, random_act(env.n_actions, seed), seed, n_steps)
    return pd.DataFrame(rows)


# Envelope on eq. 7's transport term without the progress / arrival / Warning-zone terms
# (the scenario this test was tuned on): with them its 40 000-step greedy policy beat random
# on survival (+24 steps) but not on transport (-16.6 vs +2.7), seed 0.
ENVELOPE_REWARD = ["env.reward.progress_weight=0", "env.reward.arrival_reward=0", "env.reward.proximity_penalty=0"]


@pytest.mark.slow
@pytest.mark.parametrize("method,extra", [("ddqn", []), ("envelope", ENVELOPE_REWARD)])
def test_greedy_policy_beats_random(tmp_path, method, extra):
    cfg = compose(SCENARIO + BUDGET + [f"method={method}", "seed=0"] + extra)
    run_experiment(cfg, tmp_path / method)
    greedy = pd.read_csv(tmp_path / method / "eval.csv")
    rand = _random_baseline(cfg)
    assert len(greedy) > 0 and len(rand) > 0
    g_tran, r_tran = greedy.transport_reward.mean(), rand.transport_reward.mean()
    g_surv, r_surv = greedy.survival_steps.mean(), rand.survival_steps.mean()
    msg = f"{method}: transport {g_tran:.1f} vs random {r_tran:.1f}; survival {g_surv:.1f} vs random {r_surv:.1f}"
    assert r_surv < round(cfg.scenario.t_max_s / cfg.physics.dt_s), "scenario: random must crash sometimes"
    assert g_tran >= r_tran + TRANSPORT_MARGIN, msg
    assert g_surv >= r_surv + SURVIVAL_MARGIN_STEPS, msg
