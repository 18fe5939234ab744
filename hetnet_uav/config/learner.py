"""Learners: Double DQN (SB3) and Envelope MORL (owned by the learn layer)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List

from .fields import bounded


@dataclass
class ShieldConfig:
    """The separation shield after the policy (``learn/shield.py``)."""

    enabled: bool = False
    margin_factor: float = bounded(2.0, gt=0.0, le=20.0)  # closest approach kept to every neighbour [d_safe]
    horizon_s: float = bounded(2.0, gt=0.0, le=10.0)  # look-ahead of the closest-approach prediction [s]
    bounds_margin_m: float = bounded(2.0, ge=0.0)  # distance kept from the airspace faces after horizon_s [m]
    shielded_target: bool = True  # the bootstrap's argmax only over actions the shield allows in s'


@dataclass
class LearnerConfig:
    """Hyper-parameters shared by both learners; Envelope adds its own below."""

    name: str = bounded(choices=["ddqn", "envelope"])
    learning_rate: float = bounded(gt=0.0, le=1.0)
    gamma: float = bounded(ge=0.0, le=1.0)  # gamma_d, discount
    target_update_interval: int = bounded(ge=1)  # in target_update_unit
    target_update_unit: str = bounded("gradient_steps", choices=["gradient_steps", "uav_transitions"])
    uav_transitions_per_gradient_step: int = bounded(0, ge=0)  # replay ratio, constant across M (0: gradient_steps)
    n_steps: int = bounded(1, ge=1, le=100)  # n-step returns (ddqn; SB3's n-step replay)
    q_head: str = bounded("flat", choices=["flat", "factored"])  # ddqn: V + A_mot(p) + A_tele(c), or one flat head
    motion_features: List[str] = bounded(default_factory=list, choices=["target_near", "target_boundary", "neighbour_approach", "primitive_clearance"])  # factored ddqn: seen by V + A_mot only
    tele_hysteresis: float = bounded(0.0, ge=0.0)  # factored ddqn: leave the serving node only for A_tele gain > this
    tele_hysteresis_scale: str = bounded("q", choices=["q", "alpha2"])  # factored ddqn; alpha2: the offset x alpha2 / default alpha2 (edge tier)
    tele_time_to_trigger_s: float = bounded(0.0, ge=0.0, le=10.0)  # deployed policy: a node request is executed after this long unchanged (A3 TTT)
    shield: ShieldConfig = field(default_factory=ShieldConfig)  # separation shield on every action taken
    buffer_size: int = bounded(ge=1)
    batch_size: int = bounded(ge=1)
    learning_starts: int = bounded(ge=0)
    train_freq: int = bounded(ge=1)  # vector steps between gradient updates
    gradient_steps: int = bounded(ge=1)
    exploration_fraction: float = bounded(ge=0.0, le=1.0)
    exploration_initial_eps: float = bounded(ge=0.0, le=1.0)
    exploration_final_eps: float = bounded(ge=0.0, le=1.0)
    exploration_hold_max_s: float = bounded(0.0, ge=0.0, le=60.0)  # temporally extended epsilon-greedy: a random action held up to this long (0 or one step: plain epsilon-greedy)
    exploration_hold_exponent: float = bounded(2.0, gt=1.0, le=10.0)  # P(hold k steps) ∝ k^-exponent
    net_arch: List[int] = bounded(default_factory=lambda: [256, 256], ge=1, min_length=1)  # hidden layer widths
    max_grad_norm: float = bounded(gt=0.0)
    deploy_average_uav_steps: float = bounded(0.0, ge=0.0)  # deployed greedy policy: running average of the online weights over this many UAV transitions (0: the online network)
    # Envelope MORL only
    num_sample_weights: int = bounded(1, ge=1)
    homotopy_initial: float = bounded(0.0, ge=0.0, le=1.0)
    homotopy_final: float = bounded(1.0, ge=0.0, le=1.0)
    homotopy_fraction: float = bounded(0.5, ge=0.0, le=1.0)
    double_q: bool = True  # envelope target: online net picks (a', w'), target net evaluates
    vector_loss: str = bounded("huber", choices=["huber", "mse"])  # envelope L_A: smooth-L1 or squared
    include_eval_weights: bool = True  # envelope: alpha is one of the N_w preferences of every update
    train_preferences: str = bounded("sample", choices=["sample", "fixed"])  # per-flight w ~ U(simplex), or alpha
