"""Save -> load gives identical greedy actions; the factory maps the config onto SB3 arguments."""

from __future__ import annotations

import numpy as np
import torch as th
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


def test_motion_features_reach_v_and_a_mot_but_not_a_tele(tmp_path):
    """learner.motion_features: the target-sphere edge moves V and A_mot, never A_tele; it survives save/load."""
    cfg = compose(OV + ["method=ddqn", "env.observation.target_boundary=true",
                        "learner.motion_features=[target_boundary]"])
    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec, run_dir=tmp_path)
    col = vec.env.obs_builder.slices["target_boundary"].start
    assert model.q_net.motion_columns == (col,)
    obs = np.repeat(vec.reset()[:1], 2, axis=0)
    obs[0, col], obs[1, col] = -1.0, 1.0  # inside the sphere, 2 m outside it
    x = th.as_tensor(obs)
    with th.no_grad():
        v, a_mot, a_tele = model.q_net.heads(x)
    np.testing.assert_allclose(a_tele[0].numpy(), a_tele[1].numpy(), atol=1e-6)  # the node choice cannot see it
    assert (a_mot[0] - a_mot[1]).abs().max() > 1e-4 and (v[0] - v[1]).abs().max() > 1e-4
    model.save(tmp_path / "m.zip")
    loaded = load_learner(cfg, tmp_path / "m.zip")
    assert loaded.q_net.motion_columns == (col,)
    with th.no_grad():
        np.testing.assert_array_equal(loaded.q_net(x).numpy(), model.q_net(x).numpy())


def test_motion_features_need_the_factored_ddqn_head_and_the_group_on():
    from hetnet_uav.config.validate import ConfigError

    with pytest.raises(ConfigError, match="env.observation.target_boundary is false"):
        compose(OV + ["method=ddqn", "env.observation.target_boundary=false"])  # method=ddqn's branch, feature off
    with pytest.raises(ConfigError, match="learner.q_head=factored"):
        compose(OV + ["method=ddqn", "learner.q_head=flat", "env.observation.target_boundary=true",
                      "learner.motion_features=[target_boundary]"])
    with pytest.raises(ConfigError, match="learner.motion_features"):
        compose(OV + ["method=ddqn", "learner.motion_features=[serving_node]"])


