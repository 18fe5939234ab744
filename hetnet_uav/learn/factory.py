"""Build (or load) the learner of ``cfg.learner`` on a VecEnv whose slots are UAVs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.logger import configure

from .ddqn import DoubleDQN
from .envelope import EnvelopeMORL

LEARNERS = {"ddqn": DoubleDQN, "envelope": EnvelopeMORL}


def eval_alpha(cfg) -> np.ndarray:
    """The fixed preference alpha ``(3,)`` of ``env.reward`` (projected onto the simplex if configured)."""
    alpha = np.asarray(list(cfg.env.reward.alpha), dtype=np.float64)
    if cfg.env.reward.normalize_alpha:
        alpha = alpha / alpha.sum()
    return alpha


def sb3_kwargs(cfg) -> dict:
    """SB3 DQN constructor arguments from ``cfg.learner`` / ``cfg.train`` (shared by both learners)."""
    lc = cfg.learner
    return dict(
        learning_rate=float(lc.learning_rate),
        gamma=float(lc.gamma),
        target_update_interval=int(lc.target_update_interval),  # UAV transitions: SB3 divides by n_envs
        buffer_size=int(lc.buffer_size),
        batch_size=int(lc.batch_size),
        learning_starts=int(lc.learning_starts),
        train_freq=(int(lc.train_freq), "step"),
        gradient_steps=int(lc.gradient_steps),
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
    model = LEARNERS[name]("MlpPolicy", vec_env, **kwargs)
    attach_logger(model, cfg, run_dir)
    return model


def load_learner(cfg, path: str | os.PathLike, vec_env=None, run_dir: str | os.PathLike | None = None):
    """Load a ``model.zip`` of ``cfg.learner.name`` (optionally bound to ``vec_env``)."""
    set_torch_threads(cfg)
    cls = LEARNERS[str(cfg.learner.name)]
    model = cls.load(str(path), env=vec_env, device=str(cfg.train.device))
    if isinstance(model, EnvelopeMORL):
        model.set_eval_weights(eval_alpha(cfg))
    attach_logger(model, cfg, run_dir)
    return model
