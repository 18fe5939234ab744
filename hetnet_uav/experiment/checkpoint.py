"""Checkpoints of a run: ``model.zip`` (SB3 format) + ``checkpoint.json`` (progress, no replay buffer).

``checkpoint.json`` holds what a resume needs to continue without duplicating or losing
CSV rows: the UAV steps done, the row counts of ``episodes.csv`` / ``steps.csv`` and the
next ``steps.csv`` sample time. Files are written to a temporary name and renamed, so an
interrupt never leaves a half-written checkpoint. A copy of each model goes to
``checkpoints/model_<uav_steps>.zip``.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from hetnet_uav.config import UserError


class RunError(UserError):
    """A run directory problem (unwritable, no checkpoint to resume, ...). ``str()`` is one line."""


@dataclass
class CheckpointState:
    """Progress metadata of ``checkpoint.json``."""

    uav_steps: int = 0  # UAV transitions trained (SB3 num_timesteps)
    global_step: int = 0  # vector (swarm) steps
    sim_time_s: float = 0.0
    episodes_rows: int = 0  # rows of episodes.csv belonging to this checkpoint
    steps_rows: int = 0  # rows of steps.csv
    next_steps_sample_s: float = 0.0
    total_uav_steps: int = 0
    complete: bool = False  # training budget reached
    resumes: int = 0
    method: str = ""
    learner: str = ""
    model: str = "model.zip"
    wall_time_s: float = 0.0
    saved_at: str = ""
    extra: dict = field(default_factory=dict)


class Checkpointer:
    """Writes and reads the checkpoint of one run directory."""

    def __init__(self, run_dir: str | os.PathLike, keep_history: bool = True, save_replay_buffer: bool = False):
        self.run_dir = Path(run_dir)
        self.keep_history, self.save_replay_buffer = keep_history, save_replay_buffer
        self.model_path = self.run_dir / "model.zip"
        self.meta_path = self.run_dir / "checkpoint.json"
        self.replay_path = self.run_dir / "checkpoints" / "replay_buffer.pkl"

    def exists(self) -> bool:
        return self.meta_path.is_file() and self.model_path.is_file()

    def load_state(self) -> CheckpointState:
        if not self.meta_path.is_file():
            raise RunError(f"resume=true but there is no checkpoint in {self.run_dir} (checkpoint.json missing); "
                           "start without resume=true, or: uav-hier train resume=true run_dir=<the interrupted run>")
        if not self.model_path.is_file():
            raise RunError(f"resume=true but {self.model_path} is missing (checkpoint.json without its model)")
        try:
            data = json.loads(self.meta_path.read_text())
        except (OSError, ValueError) as exc:
            raise RunError(f"cannot read {self.meta_path}: {exc}") from exc
        known = set(CheckpointState.__dataclass_fields__)
        return CheckpointState(**{k: v for k, v in data.items() if k in known})

    def save(self, model, state: CheckpointState) -> None:
        """Save ``model`` and ``state`` (atomically); ``state.saved_at`` is set here."""
        state.saved_at = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        tmp_model = self.run_dir / "model.tmp.zip"
        model.save(str(tmp_model))
        os.replace(tmp_model, self.model_path)
        if self.keep_history:
            hist = self.run_dir / "checkpoints"
            hist.mkdir(exist_ok=True)
            shutil.copyfile(self.model_path, hist / f"model_{state.uav_steps}.zip")
        if self.save_replay_buffer and getattr(model, "replay_buffer", None) is not None:
            self.replay_path.parent.mkdir(exist_ok=True)
            model.save_replay_buffer(str(self.replay_path))
        tmp_meta = self.meta_path.with_suffix(".json.tmp")
        tmp_meta.write_text(json.dumps(asdict(state), indent=2))
        os.replace(tmp_meta, self.meta_path)
