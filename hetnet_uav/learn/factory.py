"""Build (or load) the learner of ``cfg.learner`` on a VecEnv whose slots are UAVs."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.logger import configure

from .ddqn import DoubleDQN
from .device_buffer import replay_buffer_kwargs  # scale-io: replay on the torch device (CUDA)
from .envelope import EnvelopeMORL
from .exploration import HeldExploration
from .handover import TimeToTrigger
from .shield import SeparationShield

LEARNERS = {"ddqn": DoubleDQN, "envelope": EnvelopeMORL}


def eval_alpha(cfg) -> np.ndarray:
    """The fixed preference alpha ``(3,)`` of ``env.reward`` (projected onto the simplex if configured)."""
    alpha = np.asarray(list(cfg.env.reward.alpha), dtype=np.float64)
    if cfg.env.reward.normalize_alpha:
        alpha = alpha / alpha.sum()
    return alpha


def gradient_steps_per_update(cfg) -> int:
    """Gradient steps after every ``train_freq`` vector steps.

    With ``learner.uav_transitions_per_gradient_step = k > 0`` (default) the replay ratio is
    constant across M: ``round(train_freq * M / k)`` steps (at least 1), i.e. one gradient
    step per k UAV transitions whatever the swarm size. ``k = 0`` uses ``learner.gradient_steps``.
    """
    lc = cfg.learner
    k = int(lc.get("uav_transitions_per_gradient_step", 0) or 0)
    if k <= 0:
        return int(lc.gradient_steps)
    return max(1, int(round(int(lc.train_freq) * int(cfg.scenario.num_uavs) / k)))


def deploy_average_steps(cfg) -> float:
    """τ of the deployed network's running average in gradient steps (``learn/averaging.py``):
    ``learner.deploy_average_uav_steps`` over the UAV transitions per gradient step (0: off)."""
    lc = cfg.learner
    uav_steps = float(lc.get("deploy_average_uav_steps", 0.0) or 0.0)
    if uav_steps <= 0:
        return 0.0
    k = int(lc.get("uav_transitions_per_gradient_step", 0) or 0)
    per_step = k if k > 0 else int(lc.train_freq) * int(cfg.scenario.num_uavs) / max(int(lc.gradient_steps), 1)
    return max(1.0, uav_steps / per_step)


def sb3_kwargs(cfg) -> dict:
    """SB3 DQN constructor arguments from ``cfg.learner`` / ``cfg.train`` (shared by both learners)."""
    lc = cfg.learner
    return dict(
        learning_rate=float(lc.learning_rate),
        gamma=float(lc.gamma),
        # gradient_steps: TargetSyncMixin counts our own updates; uav_transitions: SB3 divides by n_envs
        target_update_interval=int(lc.target_update_interval),
        buffer_size=int(lc.buffer_size),
        batch_size=int(lc.batch_size),
        learning_starts=int(lc.learning_starts),
        train_freq=(int(lc.train_freq), "step"),
        gradient_steps=gradient_steps_per_update(cfg),
        exploration_fraction=float(lc.exploration_fraction),
        exploration_initial_eps=float(lc.exploration_initial_eps),
        exploration_final_eps=float(lc.exploration_final_eps),
        max_grad_norm=float(lc.max_grad_norm),
        policy_kwargs=dict(net_arch=[int(n) for n in lc.net_arch]),
        device=str(cfg.train.device),
        seed=int(cfg.seed),
        verbose=0,
    )


def envelope_kwargs(cfg) -> dict:
    """The Envelope-only arguments."""
    lc = cfg.learner
    return dict(
        reward_dim=3,
        eval_weights=eval_alpha(cfg).tolist(),
        num_sample_weights=int(lc.num_sample_weights),
        homotopy_initial=float(lc.homotopy_initial),
        homotopy_final=float(lc.homotopy_final),
        homotopy_fraction=float(lc.homotopy_fraction),
        double_q=bool(lc.get("double_q", True)),
        train_preferences=str(lc.get("train_preferences", "sample")),
        vector_loss=str(lc.get("vector_loss", "huber")),
        include_eval_weights=bool(lc.get("include_eval_weights", True)),
    )


def set_torch_threads(cfg) -> None:
    """``torch.set_num_threads(train.torch_threads)`` (one intra-op pool; the env is single-threaded)."""
    th.set_num_threads(int(cfg.train.torch_threads))


def attach_logger(model, cfg, run_dir: str | os.PathLike | None) -> None:
    """SB3 logger: TensorBoard under ``run_dir/tb`` if ``train.tensorboard``, else silent."""
    formats = []
    folder = None
    if run_dir is not None and cfg.train.tensorboard:
        folder = str(Path(run_dir) / "tb")
        formats = ["tensorboard"]
    model.set_logger(configure(folder, formats))


def make_learner(cfg, vec_env, run_dir: str | os.PathLike | None = None):
    """A fresh :class:`DoubleDQN` or :class:`EnvelopeMORL` for ``cfg.learner.name`` on ``vec_env``.

    :param cfg: root config.
    :param vec_env: SB3 VecEnv with one slot per UAV (``SwarmVecEnv``); Envelope needs
        ``info["reward_vector"]`` in every slot's info.
    :param run_dir: where ``tb/`` goes (None: no TensorBoard).
    """
    set_torch_threads(cfg)
    name = str(cfg.learner.name)
    if name not in LEARNERS:
        raise ValueError(f"learner.name={name!r}; allowed: {', '.join(LEARNERS)}")
    kwargs = sb3_kwargs(cfg)
    if name == "envelope":
        kwargs.update(envelope_kwargs(cfg))
    if str(cfg.learner.get("q_head", "flat")) == "factored":
        core = vec_env.env if hasattr(vec_env, "env") else vec_env
        kwargs["policy_kwargs"]["action_factors"] = (int(core.num_primitives), int(core.num_nodes))
        motion = motion_columns(cfg, core.obs_builder)
        if motion:
            kwargs["policy_kwargs"]["motion_columns"] = motion
    n_steps = int(cfg.learner.get("n_steps", 1))
    if n_steps > 1:  # ddqn: SB3's n-step replay; envelope: MONStepReplayBuffer (vector sums, gamma^n bootstrap)
        kwargs["n_steps"] = n_steps
    kwargs.update(replay_buffer_kwargs(cfg, kwargs))  # scale-io: {} unless train.device is CUDA (ddqn)
    model = LEARNERS[name]("MlpPolicy", vec_env, **kwargs)
    configure_acting(model, cfg, vec_env)
    attach_logger(model, cfg, run_dir)
    return model


def motion_columns(cfg, builder) -> tuple[int, ...]:
    """The observation columns of ``learner.motion_features`` (seen by V and A_mot only)."""
    cols: list[int] = []
    for name in list(cfg.learner.get("motion_features", []) or []):
        if name not in builder.slices:
            raise ValueError(f"learner.motion_features: {name!r} is not in the observation; "
                             f"turn on env.observation.{name}")
        cols.extend(range(builder.slices[name].start, builder.slices[name].stop))
    return tuple(cols)


def configure_acting(model, cfg, env=None) -> None:
    """Settings that live outside SB3's constructor: the target-update unit, the deployed network's
    averaging horizon, the handover
    time-to-trigger, and for the factored DDQN head the handover hysteresis and where the
    serving one-hot is in o_t."""
    model.target_update_unit = str(cfg.learner.get("target_update_unit", "gradient_steps"))
    model.deploy_average_steps = deploy_average_steps(cfg)
    hold_steps = max(1, int(round(float(cfg.learner.get("exploration_hold_max_s", 0.0)) / float(cfg.physics.dt_s))))
    model.explore = HeldExploration(hold_steps, float(cfg.learner.get("exploration_hold_exponent", 2.0)))
    core = getattr(env, "env", env) if env is not None else None
    builder = getattr(core, "obs_builder", None) if core is not None else None
    if builder is None:  # load without an env: rebuild the layout from the config
        from hetnet_uav.env.observation import builder_from_config

        builder = builder_from_config(cfg)
    model.shield = make_shield(cfg, builder)
    model.shielded_target = bool(cfg.learner.get("shield", {}).get("shielded_target", True))
    model.tele_hysteresis = float(cfg.learner.get("tele_hysteresis", 0.0))
    link = builder.slices.get("link")
    model.serving_obs_slice = (int(link.start), int(builder.num_nodes)) if link is not None else None
    ttt_steps = int(round(float(cfg.learner.get("tele_time_to_trigger_s", 0.0)) / float(cfg.physics.dt_s)))
    model.handover_trigger = TimeToTrigger(ttt_steps) if ttt_steps > 1 else None
    scale = str(cfg.learner.get("tele_hysteresis_scale", "q"))
    if scale not in ("q", "alpha2"):
        raise ValueError(f"learner.tele_hysteresis_scale={scale!r}; allowed: q, alpha2")
    weights = builder.slices.get("weights")
    model.tele_hysteresis_alpha2 = None
    if scale == "alpha2":
        if weights is None:
            raise ValueError("learner.tele_hysteresis_scale=alpha2 reads alpha2 from the observation: "
                             "it needs env.observation.weights=true")
        from hetnet_uav.env.reward import RewardModel

        model.tele_hysteresis_alpha2 = (int(weights.start) + 1, float(RewardModel(cfg.env.reward).default_alpha[1]))


def make_shield(cfg, obs_builder) -> SeparationShield | None:
    """The :class:`SeparationShield` of ``learner.shield`` (None when disabled)."""
    shield_cfg = cfg.learner.get("shield")
    if shield_cfg is None or not bool(shield_cfg.get("enabled", False)):
        return None
    from hetnet_uav.sim.primitives import PrimitiveTable

    velocity_mps = PrimitiveTable(cfg.physics.controller).velocity_mps
    return SeparationShield.from_config(shield_cfg, obs_builder, velocity_mps, float(cfg.scenario.d_safe_m))


def load_learner(cfg, path: str | os.PathLike, vec_env=None, run_dir: str | os.PathLike | None = None):
    """Load a ``model.zip`` of ``cfg.learner.name`` (optionally bound to ``vec_env``)."""
    set_torch_threads(cfg)
    cls = LEARNERS[str(cfg.learner.name)]
    with warnings.catch_warnings():  # SB3 restores its own n-step buffer class and warns that n_steps is "ignored"
        warnings.filterwarnings("ignore", message=".*n_steps.*is ignored.*")
        model = cls.load(str(path), env=vec_env, device=str(cfg.train.device))
    configure_acting(model, cfg, vec_env)
    if isinstance(model, EnvelopeMORL):
        model.set_eval_weights(eval_alpha(cfg))
    attach_logger(model, cfg, run_dir)
    return model
