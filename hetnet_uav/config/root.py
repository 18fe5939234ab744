"""The root structured config and its registration with Hydra's ConfigStore."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from hydra.core.config_store import ConfigStore

from .cognition import CognitionConfig, LLMConfig, MethodConfig
from .env import EnvConfig
from .fields import bounded
from .learner import LearnerConfig
from .physics import PhysicsConfig
from .radio import RadioConfig
from .scenario import ScenarioConfig
from .train import TrainConfig


@dataclass
class RootConfig:
    """One experiment: scenario, physics, radio, env, method, learner, LLM tiers, budget."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    radio: RadioConfig = field(default_factory=RadioConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    method: MethodConfig = field(default_factory=MethodConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    cognition: CognitionConfig = field(default_factory=CognitionConfig)
    llm: LLMConfig = field(default_factory=LLMConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    seed: int = bounded(0, ge=0)
    resume: bool = False  # continue the run in the current run directory
    run_dir: Optional[str] = None  # eval / render: the run directory to read


def register_configs() -> None:
    """Register the root schema so that ``conf/config.yaml`` can extend it."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=RootConfig)
