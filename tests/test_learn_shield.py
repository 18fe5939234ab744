"""The separation shield after the policy (learn/shield.py): closest approaches by hand, the
keep-right sidestep, bounds, and that it is on every action a learner takes."""

from __future__ import annotations

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.env.core import SwarmEnv
from hetnet_uav.env.vec import SwarmVecEnv
from hetnet_uav.learn.evaluate import rollout
from hetnet_uav.learn.factory import load_learner, make_learner, make_shield
from hetnet_uav.learn.reference import make_reference_policy
from hetnet_uav.learn.reference_bench import summarize

CRUISE_MPS = 12.0  # physics.controller.cruise_speed_mps
SHIELD_ON = ["learner.shield.enabled=true"]  # our extension: off in the paper's setting


def _head_on(gap_m: float = 20.0, lateral_m: float = 0.0):
    """Two UAVs on the corridor axis flying at each other at cruise speed, targets behind each other."""
    cfg = compose(SHIELD_ON + ["scenario.num_uavs=2", "scenario.num_tbs=0"])
    env = SwarmEnv(cfg)
    env.reset(seed=3)
    y, z = 500.0, 120.0
    env.swarm.set_state([0, 1], np.array([[400.0, y, z], [400.0 + gap_m, y + lateral_m, z]]),
                        vel_mps=np.array([[CRUISE_MPS, 0, 0], [-CRUISE_MPS, 0, 0]]),
                        target_m=np.array([[700.0, y, z], [100.0, y + lateral_m, z]]))
    return cfg, env, env._observe()


def test_closest_approach_by_hand():
    cfg, env, obs = _head_on(gap_m=20.0)
    shield = make_shield(cfg, env.obs_builder)
    names = list(env.primitive_names)
    d = shield.closest_approach_m(obs)[0]
    # +x: r = (20, 0, 0), dv = (-24, 0, 0): contact at t = 0.83 s
    assert d[names.index("+x")] == pytest.approx(0.0, abs=1e-4)
    # -y: dv = (-12, 12, 0), t* = 240 / 288 s, closest (10, 10, 0) -> 14.14 m
    assert d[names.index("-y")] == pytest.approx(np.hypot(10.0, 10.0), rel=1e-4)
    # hover: dv = (-12, 0, 0), contact at 1.67 s, within the 2 s horizon
    assert d[names.index("hover")] == pytest.approx(0.0, abs=1e-4)
    # -x: dv = (0, 0, 0), the gap stays 20 m
    assert d[names.index("-x")] == pytest.approx(20.0, rel=1e-4)


def test_head_on_sidesteps_to_the_right_and_keeps_the_node():
    cfg, env, obs = _head_on(gap_m=20.0)
    shield = make_shield(cfg, env.obs_builder)
    names, n = list(env.primitive_names), env.num_nodes
    plus_x = names.index("+x")
    node = 0
    out = shield(obs, np.array([plus_x * n + node, names.index("-x") * n + node]))
    # UAV 0 heads +x: its right is -y; UAV 1 heads -x: its right is +y (both keep right)
    assert out[0] // n == names.index("-y") and out[0] % n == node
    assert out[1] // n == names.index("+y") and out[1] % n == node
    assert shield.n_replaced == 2


def test_safe_requests_pass_unchanged():
    cfg, env, obs = _head_on(gap_m=45.0, lateral_m=15.0)  # passes 15 m abeam: above 2 d_safe = 10 m
    shield = make_shield(cfg, env.obs_builder)
    names, n = list(env.primitive_names), env.num_nodes
    acts = np.array([names.index("+x") * n, names.index("-x") * n])
    np.testing.assert_array_equal(shield(obs, acts), acts)
    assert shield.n_replaced == 0
    # a single observation row works too
    assert shield(obs[0], acts[0]) == acts[0]


def test_bounds_keep_a_uav_below_the_ceiling():
    cfg = compose(SHIELD_ON + ["scenario.num_uavs=1", "scenario.num_tbs=0"])
    env = SwarmEnv(cfg)
    env.reset(seed=1)
    top_m = float(cfg.scenario.airspace_size_m[2])
    env.swarm.set_state([0], np.array([[500.0, 500.0, top_m - 3.0]]), target_m=np.array([[800.0, 500.0, 120.0]]))
    shield = make_shield(cfg, env.obs_builder)
    names, n = list(env.primitive_names), env.num_nodes
    out = shield(env._observe(), np.array([names.index("+z") * n]))
    assert out[0] // n != names.index("+z")


def test_shield_removes_the_naive_controllers_collisions():
    """The go-to-target controller without separation collides on >= 10 % of flights in the
    congested corridor (M = 20, test_reference_policies); behind the shield it does not, and it
    still reaches its targets."""
    cfg = compose(SHIELD_ON + ["method=scripted", "method.avoid_neighbours=false", "scenario.num_uavs=20"])
    rows_naive, rows_shield = [], []
    for seed in (1000, 1001):
        env = SwarmEnv(cfg)
        policy = make_reference_policy(env, cfg.method, seed=seed)
        rows_naive += rollout(env, policy, seed, 1200)
        env = SwarmEnv(cfg)
        policy = make_reference_policy(env, cfg.method, seed=seed)
        shield = make_shield(cfg, env.obs_builder)
        rows_shield += rollout(env, lambda o: shield(o, policy(o)), seed, 1200)
    naive, shielded = summarize(rows_naive), summarize(rows_shield)
    assert naive["collision"] >= 0.10, naive
    assert shielded["collision"] <= 0.02, shielded
    assert shielded["reached"] >= 0.85, shielded


# the shield is our extension, off in the paper's setting: these tests switch it on
OV = ["scenario.num_uavs=6", "scenario.num_tbs=1", "scenario.t_max_s=4", "learner.learning_starts=400",
      "learner.batch_size=32", "learner.net_arch=[32,32]", "learner.buffer_size=2000", "train.tensorboard=false",
      "learner.shield.enabled=true"]


@pytest.mark.parametrize("method", ["ddqn", "envelope"])
def test_learners_fly_only_shielded_actions(tmp_path, method):
    """Warm-up, ε-greedy and greedy actions all pass the shield; the replay buffer holds the
    shielded (flown) actions; a loaded model rebuilds its shield from the config."""
    cfg = compose(OV + [f"method={method}"])
    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec, run_dir=tmp_path)
    assert model.shield is not None
    model.learn(1200)
    buf = model.replay_buffer
    obs = buf.observations[:buf.pos].reshape(-1, buf.observations.shape[-1])
    acts = buf.actions[:buf.pos].reshape(-1).astype(np.int64)
    np.testing.assert_array_equal(model.shield(obs, acts), acts)  # nothing left to replace
    assert model.shield.n_replaced > 0  # and the shield did act on this crowded, random start
    greedy = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(model.shield(obs, greedy), greedy)
    model.save(tmp_path / "m.zip")
    loaded = load_learner(cfg, tmp_path / "m.zip")
    assert loaded.shield is not None and loaded.shield is not model.shield
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], greedy)


def test_shield_can_be_switched_off():
    cfg = compose(OV + ["learner.shield.enabled=false"])
    model = make_learner(cfg, SwarmVecEnv(SwarmEnv(cfg)))
    assert model.shield is None
    default = compose(OV[:-1])  # the paper's setting: no shield
    assert make_learner(default, SwarmVecEnv(SwarmEnv(default))).shield is None


def test_bootstrap_picks_only_actions_the_shield_allows():
    """DDQN: the target's argmax over Q_online(s', .) skips actions the shield would replace in s'
    (head-on: +x); Envelope: the same mask on its (a', w') search."""
    import torch as th

    from hetnet_uav.learn.ddqn import double_dqn_target
    from hetnet_uav.learn.envelope import envelope_target
    from hetnet_uav.learn.shield import ShieldMixin

    cfg, env, obs = _head_on(gap_m=20.0)
    holder = ShieldMixin()
    holder.shield = make_shield(cfg, env.obs_builder)
    names, n_act = list(env.primitive_names), env.n_actions
    plus_x, minus_x = names.index("+x"), names.index("-x")
    next_obs = th.as_tensor(obs[:1])
    q_online = th.zeros(1, n_act)
    q_online[0, plus_x] = 10.0  # the unshielded argmax
    q_online[0, minus_x] = 5.0  # allowed (the gap stays 20 m)
    q_target = th.arange(n_act, dtype=th.float32).reshape(1, -1)  # value = action id
    masked = holder.shielded_next_q(next_obs, q_online)
    y = double_dqn_target(th.zeros(1, 1), th.zeros(1, 1), 1.0, masked, q_target)
    assert y.item() == pytest.approx(float(minus_x))
    assert double_dqn_target(th.zeros(1, 1), th.zeros(1, 1), 1.0, q_online, q_target).item() == pytest.approx(plus_x)
    # envelope: B = 1, I = 1 preference, A actions, K = 3
    q_sel = th.zeros(1, 1, n_act, 3)
    q_sel[0, 0, plus_x] = 10.0
    q_sel[0, 0, minus_x] = 5.0
    q_eval = th.arange(n_act, dtype=th.float32).reshape(1, 1, n_act, 1).expand(1, 1, n_act, 3)
    allowed = th.as_tensor(holder.shield.allowed_actions(obs[:1]))
    w = th.tensor([[0.0, 0.5, 0.5]])  # a zero weight must not turn -inf into NaN
    y_env = envelope_target(th.zeros(1, 3), th.zeros(1, 1), 1.0, w, q_sel, q_eval, allowed)
    assert th.allclose(y_env, th.full((1, 1, 3), float(minus_x)))


def test_tensor_form_of_the_allowed_actions_equals_numpy():
    """The bootstrap mask a GPU learner computes on its device: the numpy form's, on real
    observations of a crowded corridor (many neighbours in range) and on the head-on pair."""
    import torch as th

    cfg = compose(SHIELD_ON + ["scenario.num_uavs=200"])
    env = SwarmEnv(cfg)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    batches = []
    for _ in range(40):
        obs = env.step(rng.integers(0, env.n_actions, env.num_uavs))[0]
        batches.append(obs)
    shield = make_shield(cfg, env.obs_builder)
    obs = np.concatenate(batches)
    ref = shield.allowed_actions(obs)
    got = shield.allowed_actions_tensor(th.as_tensor(obs)).numpy()
    np.testing.assert_array_equal(got, ref)
    assert 0.0 < ref.mean() < 1.0  # the shield both allows and forbids here
    cfg2, env2, head_on = _head_on(gap_m=20.0)
    shield2 = make_shield(cfg2, env2.obs_builder)
    mask = shield2.allowed_actions(head_on)
    np.testing.assert_array_equal(shield2.allowed_actions_tensor(th.as_tensor(head_on)).numpy(), mask)
    assert not mask.all()  # +x is forbidden head-on


def test_shielded_target_on_device_equals_the_cpu_path():
    import torch as th

    from hetnet_uav.learn.shield import ShieldMixin

    cfg, env, obs = _head_on(gap_m=20.0)
    holder = ShieldMixin()
    holder.shield = make_shield(cfg, env.obs_builder)
    q = th.randn(2, env.n_actions)
    cpu = holder.shielded_next_q(th.as_tensor(obs), q)
    holder.shield_on_device = True
    dev = holder.shielded_next_q(th.as_tensor(obs), q)
    assert th.equal(cpu, dev) and th.isinf(cpu).any()


def test_shield_mask_stays_on_the_gpu():
    """On CUDA the bootstrap mask is computed on the device (no host copy of the batch)."""
    import torch as th

    if not th.cuda.is_available():
        pytest.skip("CUDA not available")
    from hetnet_uav.learn.shield import ShieldMixin

    cfg, env, obs = _head_on(gap_m=20.0)
    holder = ShieldMixin()
    holder.shield = make_shield(cfg, env.obs_builder)
    allowed = holder.shield_allowed(th.as_tensor(obs, device="cuda"))
    assert allowed.device.type == "cuda"
    np.testing.assert_array_equal(allowed.cpu().numpy(), holder.shield.allowed_actions(obs))
