"""Save -> load gives identical greedy actions; the factory maps the config onto SB3 arguments."""

from __future__ import annotations

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.env.core import SwarmEnv
from hetnet_uav.env.vec import SwarmVecEnv
from hetnet_uav.learn.ddqn import DoubleDQN
from hetnet_uav.learn.envelope import EnvelopeMORL
from hetnet_uav.learn.factory import eval_alpha, load_learner, make_learner

OV = ["scenario.num_uavs=4", "scenario.num_tbs=2", "scenario.t_max_s=2", "scenario.min_mission_distance_m=10",
      "scenario.max_mission_distance_m=30", "learner.learning_starts=100", "learner.batch_size=32",
      "learner.net_arch=[32,32]", "learner.buffer_size=2000", "train.tensorboard=false"]


@pytest.mark.parametrize("method,cls", [("ddqn", DoubleDQN), ("envelope", EnvelopeMORL)])
def test_save_load_identical_greedy_actions(tmp_path, method, cls):
    cfg = compose(OV + [f"method={method}"])
    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec, run_dir=tmp_path)
    assert isinstance(model, cls)
    model.learn(800)
    obs = [vec.reset()]
    rng = np.random.default_rng(0)
    for _ in range(40):
        obs.append(vec.step(rng.integers(vec.action_space.n, size=vec.num_envs))[0])
    batch = np.concatenate(obs)
    before = model.predict(batch, deterministic=True)[0]
    model.save(tmp_path / "m.zip")
    loaded = load_learner(cfg, tmp_path / "m.zip")
    after = loaded.predict(batch, deterministic=True)[0]
    assert before.shape == (batch.shape[0],)
    np.testing.assert_array_equal(before, after)
    assert len(np.unique(before)) >= 1 and before.max() < vec.action_space.n


def test_factory_maps_table_i_and_target_interval():
    cfg = compose(["method=ddqn", "scenario.num_uavs=5", "scenario.num_tbs=1"])
    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec)
    assert model.learning_rate == pytest.approx(1e-4)  # Table I
    assert model.gamma == pytest.approx(0.99)  # gamma_d
    assert model.target_update_interval == 500  # UAV transitions
    assert model.n_envs == 5  # one slot per UAV, one shared network
    # SB3 copies the target network every 500 // n_envs vector steps = 500 UAV transitions.
    assert max(model.target_update_interval // model.n_envs, 1) * model.n_envs == 500


def test_envelope_acts_with_the_normalized_alpha():
    cfg = compose(["method=envelope", "scenario.num_uavs=3", "scenario.num_tbs=1"] + OV[2:])
    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec)
    alpha = np.array([1.0, 0.1, 0.2])
    np.testing.assert_allclose(model.policy.eval_weights, alpha / alpha.sum())
    np.testing.assert_allclose(eval_alpha(cfg), alpha / alpha.sum())
    with pytest.raises(ValueError, match="simplex"):
        model.set_eval_weights([0.5, 0.6, 0.0])
