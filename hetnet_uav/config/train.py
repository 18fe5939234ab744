"""Training budgets (profiles smoke | quick | paper) and outputs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import List

from .fields import bounded


@dataclass
class TrainConfig:
    """How long to train and evaluate, and how often to checkpoint and log."""

    profile: str = bounded(choices=["smoke", "quick", "paper"])
    total_uav_steps: int = bounded(ge=1)  # UAV transitions of training
    checkpoint_every_uav_steps: int = bounded(ge=1)
    eval_seeds: List[int] = bounded(default_factory=lambda: [1000, 1001, 1002], ge=0, min_length=1)
    eval_duration_s: float = bounded(gt=0.0)  # simulated time per evaluation seed
    eval_motion_epsilon: float = bounded(0.0, ge=0.0, le=1.0)  # evaluation: this share of motion primitives random, node kept (0: greedy)
    steps_csv_every_s: float = bounded(gt=0.0)
    progress: str = bounded("auto", choices=["auto", "bar", "log", "none"])
    tensorboard: bool = True
    device: str = "cpu"  # cpu | auto | cuda | cuda:<n> | mps, checked against this machine
    torch_threads: int = bounded(1, ge=1)
    log_every_s: float = bounded(10.0, gt=0.0)  # wall-clock interval of plain progress lines
    save_replay_buffer: bool = False  # also checkpoint the replay buffer (large) for an exact resume
    eval_trajectory: bool = True  # write eval_trajectory.npz for the first eval seed
