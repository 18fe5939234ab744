"""Reliability of checkpoints and resume (issue 12, items 1-6, full disk, issue 11's memory on
resume): a kill at each point of the checkpoint sequence, ENOSPC, a changed config, a garbage
row, two writers, stale transcript records, a truncated model.zip."""

from __future__ import annotations

import errno
import json
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hetnet_uav.config import compose
from hetnet_uav.experiment import checkpoint as ckpt_mod
from hetnet_uav.experiment.checkpoint import Checkpointer, RunDirBusy, RunDirTaken, RunError, RunLock, StorageError
from hetnet_uav.experiment.runner import evaluate_run, run_experiment

TINY = ["scenario.num_uavs=3", "scenario.num_tbs=2", "scenario.t_max_s=2", "scenario.min_mission_distance_m=10",
        "scenario.max_mission_distance_m=30", "train=smoke", "train.total_uav_steps=600",
        "train.checkpoint_every_uav_steps=200", "train.eval_seeds=[7]", "train.eval_duration_s=2",
        "train.progress=none", "train.tensorboard=false", "learner.learning_starts=100", "learner.batch_size=16",
        "learner.net_arch=[16]", "learner.buffer_size=2000", "learner.train_freq=4"]
OVERSHOOT = 4 * 3  # SB3 collects train_freq vector steps (M UAV steps each) per rollout


class Killed(BaseException):
    """Stands for kill -9: nothing of the runner's own clean-up handles it."""


def _episodes(run_dir: Path) -> pd.DataFrame:
    return pd.read_csv(run_dir / "episodes.csv")


def _assert_one_history(run_dir: Path, total: int = 600) -> dict:
    """No row lost or duplicated, the budget not overshot, every checkpoint file intact."""
    ep = _episodes(run_dir)
    assert list(ep.episode) == list(range(len(ep)))
    assert (np.diff(ep.global_step) >= 0).all()
    steps = pd.read_csv(run_dir / "steps.csv")
    np.testing.assert_allclose(np.diff(steps.sim_time_s), 1.0, atol=1e-9)  # no duplicated or missing second
    meta = json.loads((run_dir / "checkpoint.json").read_text())
    assert meta["complete"] and total <= meta["uav_steps"] < total + OVERSHOOT
    assert ep.global_step.max() <= (total + OVERSHOOT) // 3
    c = Checkpointer(run_dir)
    assert c.load_state().uav_steps == meta["uav_steps"] and c.verify_run_model() == ""
    assert not list((run_dir / "checkpoints").glob(".tmp-*"))
    assert (run_dir / "eval.csv").is_file()
    return meta


FIRST, SECOND = 201, 402  # checkpoints every 200 UAV steps land on whole swarm steps of M = 3


@pytest.mark.parametrize("stage, resumed_from", [("model", FIRST), ("staged", FIRST), ("renamed", FIRST),
                                                 ("pointer", SECOND), ("linked", SECOND)])
def test_kill_at_each_point_of_the_checkpoint_sequence(tmp_path, monkeypatch, stage, resumed_from):
    run_dir = tmp_path / "run"
    original = Checkpointer._stage
    counter = {"n": 0}

    def kill_second_checkpoint(self, name):
        if name == "model":
            counter["n"] += 1
        if counter["n"] == 2 and name == stage:
            raise Killed(stage)

    monkeypatch.setattr(Checkpointer, "_stage", kill_second_checkpoint)
    with pytest.raises(Killed):
        run_experiment(compose(TINY), run_dir)
    before = _episodes(run_dir)
    meta = json.loads((run_dir / "checkpoint.json").read_text())
    assert meta["uav_steps"] == resumed_from  # the pointer is the commit point
    assert Checkpointer(run_dir).load_state().uav_steps == resumed_from  # and it verifies
    monkeypatch.setattr(Checkpointer, "_stage", original)
    run_experiment(compose(TINY + ["resume=true"]), run_dir)
    after = _episodes(run_dir)
    meta = _assert_one_history(run_dir)
    assert meta["resumes"] == 1
    kept = json.loads((run_dir / "checkpoints" / f"ckpt_{resumed_from}" / "state.json").read_text())["episodes_rows"]
    pd.testing.assert_frame_equal(after.iloc[:kept], before.iloc[:kept])  # the checkpointed rows are kept as is


def test_disk_full_during_a_checkpoint_keeps_the_last_one(tmp_path, monkeypatch):
    run_dir = tmp_path / "run"
    original = Checkpointer._stage
    counter = {"n": 0}

    def enospc(self, name):
        if name == "model":
            counter["n"] += 1
            if counter["n"] == 2:
                raise OSError(errno.ENOSPC, "No space left on device", str(self.history / "x"))

    monkeypatch.setattr(Checkpointer, "_stage", enospc)
    with pytest.raises(StorageError) as err:
        run_experiment(compose(TINY), run_dir)
    msg = str(err.value)
    assert "\n" not in msg and "No space left on device" in msg and "previous checkpoint" in msg
    assert Checkpointer(run_dir).load_state().uav_steps == FIRST
    assert not list((run_dir / "checkpoints").glob(".tmp-*"))
    monkeypatch.setattr(Checkpointer, "_stage", original)
    run_experiment(compose(TINY + ["resume=true"]), run_dir)
    _assert_one_history(run_dir)


def test_disk_full_while_writing_a_row(tmp_path, monkeypatch):
    from hetnet_uav.experiment.recorder import CsvTable

    run_dir = tmp_path / "run"
    original = CsvTable.write
    calls = {"n": 0}

    def full(self, row):  # steps.csv: one row per simulated second; the 6th comes after the first checkpoint
        calls["n"] += 1
        if calls["n"] == 6:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        return original(self, row)

    monkeypatch.setattr(CsvTable, "write", full)
    with pytest.raises(StorageError) as err:
        run_experiment(compose(TINY), run_dir)
    assert "\n" not in str(err.value) and "resume=true" in str(err.value)
    monkeypatch.setattr(CsvTable, "write", original)
    run_experiment(compose(TINY + ["resume=true"]), run_dir)
    _assert_one_history(run_dir)


def test_resume_refuses_a_changed_config(tmp_path):
    run_dir = tmp_path / "run"
    run_experiment(compose(TINY), run_dir)
    rows = len(_episodes(run_dir))
    for change, key in (("scenario.num_uavs=2", "scenario.num_uavs"), ("learner.gamma=0.5", "learner.gamma"),
                        ("env.reward.crash_penalty=-5", "env.reward.crash_penalty"),
                        ("method=envelope", "method.name"), ("train.total_uav_steps=300", "train.total_uav_steps")):
        with pytest.raises(RunError) as err:
            run_experiment(compose(TINY + ["resume=true", change]), run_dir)
        assert key in str(err.value) and "\n" not in str(err.value), str(err.value)
    assert len(_episodes(run_dir)) == rows  # nothing written
    # a larger budget and output knobs are allowed
    run_experiment(compose(TINY + ["resume=true", "train.total_uav_steps=900", "train.progress=log",
                                   "train.eval_seeds=[8]"]), run_dir)
    _assert_one_history(run_dir, total=900)


def test_a_garbage_row_inside_the_checkpointed_rows_is_refused(tmp_path, monkeypatch):
    from hetnet_uav.env.vec import SwarmVecEnv

    run_dir = tmp_path / "run"
    original = SwarmVecEnv.step_wait
    calls = {"n": 0}

    def interrupting(self):
        calls["n"] += 1
        if calls["n"] == 170:  # 510 UAV steps: after the checkpoint at 402
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(SwarmVecEnv, "step_wait", interrupting)
    with pytest.raises(KeyboardInterrupt):
        run_experiment(compose(TINY), run_dir)
    monkeypatch.setattr(SwarmVecEnv, "step_wait", original)
    path = run_dir / "episodes.csv"
    good = path.read_bytes()
    lines = good.decode().splitlines(keepends=True)
    lines.insert(5, "garbage,line\r\n")  # a garbage line inside the checkpointed rows
    path.write_bytes("".join(lines).encode())
    with pytest.raises(RunError) as err:
        run_experiment(compose(TINY + ["resume=true"]), run_dir)
    assert "episodes.csv line 6" in str(err.value) and "\n" not in str(err.value)
    lines = good.decode().splitlines(keepends=True)
    lines.insert(4, lines[3])  # a row repeated (the count still suffices; the last real row would be cut)
    path.write_bytes("".join(lines).encode())
    with pytest.raises(RunError, match=r"line 5 has episode=2 where the checkpoint expects 3"):
        run_experiment(compose(TINY + ["resume=true"]), run_dir)
    path.write_bytes(good)
    run_experiment(compose(TINY + ["resume=true"]), run_dir)
    _assert_one_history(run_dir)


def test_resuming_a_completed_run_checks_its_csvs(tmp_path):
    """Issue 34 item 3: the garbage row an unfinished run's resume refuses is refused on a completed
    run too, and the files are left as they were (not cut)."""
    run_dir = tmp_path / "run"
    run_experiment(compose(TINY), run_dir)
    path = run_dir / "episodes.csv"
    good = path.read_bytes()
    lines = good.decode().splitlines(keepends=True)
    lines.insert(5, "garbage,line\r\n")
    path.write_bytes("".join(lines).encode())
    with pytest.raises(ckpt_mod.ResumeRefused) as err:
        run_experiment(compose(TINY + ["resume=true"]), run_dir)
    assert "episodes.csv line 6" in str(err.value) and "\n" not in str(err.value)
    assert path.read_bytes() == "".join(lines).encode()
    steps = run_dir / "steps.csv"
    s_good = steps.read_bytes()
    path.write_bytes(good)
    steps.write_bytes(s_good.replace(b"\n", b"\n1,2,3\n", 1))  # a short row in steps.csv
    with pytest.raises(RunError, match=r"steps.csv line 2 is not a row of this file"):
        run_experiment(compose(TINY + ["resume=true"]), run_dir)
    steps.write_bytes(s_good)
    summary = run_experiment(compose(TINY + ["resume=true"]), run_dir)
    assert summary["already_complete"] and summary["eval_episodes"] == len(pd.read_csv(run_dir / "eval.csv"))


def test_an_eval_csv_without_rows_of_every_seed_is_redone(tmp_path):
    """An evaluation interrupted by an older version left eval.csv header-only: resume redoes it."""
    run_dir = tmp_path / "run"
    run_experiment(compose(TINY), run_dir)
    ev = run_dir / "eval.csv"
    rows = ev.read_text().splitlines(keepends=True)
    ev.write_text(rows[0])
    summary = run_experiment(compose(TINY + ["resume=true"]), run_dir)
    assert summary["eval_episodes"] == len(rows) - 1 and ev.read_text() == "".join(rows)


def test_an_edited_value_is_caught_by_the_recorded_digest(tmp_path):
    from hetnet_uav.experiment.recorder import CsvTable, EPISODE_COLUMNS

    path = tmp_path / "e.csv"
    t = CsvTable(path, ["episode", "x"])
    for i in range(4):
        t.write({"episode": i, "x": i})
    expect = {"bytes": t.size(), "sha256": ckpt_mod.sha256_file(path)}
    t.close()
    path.write_text(path.read_text().replace("\n2,2\n", "\n2,7\n"))
    with pytest.raises(ValueError, match="differ from the ones the checkpoint recorded"):
        CsvTable(path, ["episode", "x"], keep_rows=4, id_column="episode", expect=expect)
    assert EPISODE_COLUMNS[6] == "episode"


def test_two_writers_one_run_directory(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    with RunLock(run_dir):  # another job holds it
        with pytest.raises(RunDirBusy) as err:
            run_experiment(compose(TINY), run_dir)
        assert "in use by another job" in str(err.value) and "\n" not in str(err.value)
    assert not (run_dir / "episodes.csv").exists()
    # two jobs racing: exactly one trains, the other is refused
    results = []
    cfg = compose(TINY)  # compose is not thread-safe: compose once, run twice
    threads = [threading.Thread(target=lambda: results.append(_try(cfg, run_dir))) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(results) in (["RunDirBusy", "ok"], ["RunDirTaken", "ok"])
    ep = _episodes(run_dir)
    assert ep.episode.is_unique and list(ep.episode) == list(range(len(ep)))


def _try(cfg, run_dir):
    try:
        run_experiment(cfg, run_dir)
        return "ok"
    except (RunDirBusy, RunDirTaken) as exc:
        return type(exc).__name__


def test_a_finished_run_is_not_overwritten_without_overwrite(tmp_path):
    run_dir = tmp_path / "run"
    run_experiment(compose(TINY), run_dir)
    before = (run_dir / "episodes.csv").read_text()
    with pytest.raises(RunDirTaken) as err:
        run_experiment(compose(TINY + ["seed=3"]), run_dir)
    assert "resume=true" in str(err.value) and "overwrite=true" in str(err.value)
    assert (run_dir / "episodes.csv").read_text() == before
    run_experiment(compose(TINY + ["seed=3", "overwrite=true"]), run_dir)
    assert set(_episodes(run_dir).seed) == {3}
    assert json.loads((run_dir / "checkpoint.json").read_text())["resumes"] == 0


def test_truncated_model_zip_is_named_with_the_intact_copy(tmp_path):
    run_dir = tmp_path / "run"
    run_experiment(compose(TINY), run_dir)
    (run_dir / "eval.csv").unlink()
    final = json.loads((run_dir / "checkpoint.json").read_text())["dir"]
    model = run_dir / "model.zip"
    data = model.read_bytes()
    model.unlink()  # break the hard link first: the checkpoint's copy stays intact
    model.write_bytes(data[: len(data) // 2])
    for call in (lambda: run_experiment(compose(TINY + ["resume=true"]), run_dir),
                 lambda: evaluate_run(compose(TINY), run_dir)):
        with pytest.raises(RunError) as err:
            call()
        msg = str(err.value)
        assert "model.zip is damaged" in msg and f"{final}/model.zip is intact" in msg and "\n" not in msg
    (run_dir / final / "model.zip").write_bytes(b"junk")  # and the checkpoint's own copy
    with pytest.raises(RunError, match=f"{final}/model.zip is damaged.*intact checkpoints: checkpoints/ckpt_.*ckpt_{SECOND}"):
        run_experiment(compose(TINY + ["resume=true", "train.total_uav_steps=900"]), run_dir)


def test_resume_keeps_the_few_shot_memory_and_drops_stale_transcript_records(tmp_path, monkeypatch):
    from hetnet_uav.cognition.transcript import read_transcript
    from hetnet_uav.cognition.wrapper import CognitiveSwarmEnv

    hier = TINY + ["method=hier_llm", "cognition.trigger=always", "cognition.memory_k=5"]
    run_dir = tmp_path / "run"
    saved = {}
    original_save = CognitiveSwarmEnv.save_memory

    def spy_save(self, path):
        original_save(self, path)
        saved["usable"] = self.edge.memory.usable.sum()
        saved["weights"] = self.edge.memory.weights.copy()

    counter = {"n": 0}

    def kill_third(self, name):
        if name == "model":
            counter["n"] += 1
        if counter["n"] == 3 and name == "model":
            raise Killed("third checkpoint")

    monkeypatch.setattr(CognitiveSwarmEnv, "save_memory", spy_save)
    monkeypatch.setattr(Checkpointer, "_stage", kill_third)
    with pytest.raises(Killed):
        run_experiment(compose(hier), run_dir)
    meta = json.loads((run_dir / "checkpoint.json").read_text())
    assert meta["uav_steps"] == SECOND and "memory.npz" in meta["files"] and saved["usable"] > 0
    at_checkpoint = int(saved["usable"])
    n_at_ckpt = len(list(read_transcript(_prefix(run_dir, meta))))
    n_all = len(list(read_transcript(run_dir / "llm_transcript.jsonl")))
    assert n_all > n_at_ckpt  # records of the rolled-back stretch exist before the resume
    monkeypatch.setattr(Checkpointer, "_stage", lambda self, name: None)
    loaded = {}
    original_load = CognitiveSwarmEnv.load_memory

    def spy_load(self, path):
        original_load(self, path)
        loaded["usable"] = self.edge.memory.usable.sum()
        loaded["weights"] = self.edge.memory.weights.copy()
        loaded["records"] = len(list(read_transcript(run_dir / "llm_transcript.jsonl")))

    monkeypatch.setattr(CognitiveSwarmEnv, "load_memory", spy_load)
    run_experiment(compose(hier + ["resume=true"]), run_dir)
    assert loaded["usable"] == at_checkpoint > 0  # the memory as checkpointed (not the killed stretch's)
    np.testing.assert_array_equal(loaded["weights"], np.load(run_dir / meta["dir"] / "memory.npz")["weights"])
    assert loaded["records"] == n_at_ckpt  # stale records dropped before the resumed run appended
    recs = list(read_transcript(run_dir / "llm_transcript.jsonl"))
    train = [r for r in recs if r["session"] == recs[0]["session"]]
    assert train == recs[: len(train)] and len(train) == n_at_ckpt
    _assert_one_history(run_dir)


def _prefix(run_dir: Path, meta: dict) -> Path:
    n = meta["outputs"]["llm_transcript.jsonl"]["bytes"]
    out = run_dir.parent / "prefix.jsonl"
    out.write_bytes((run_dir / "llm_transcript.jsonl").read_bytes()[:n])
    return out
