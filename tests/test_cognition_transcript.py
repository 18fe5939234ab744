"""The transcript rotates into gzip segments without losing, reordering or repeating a record;
resume cuts it back across rotations; replay reads rotated and old single-file transcripts."""

import gzip
import json

import numpy as np
import pytest

from hetnet_uav.cognition.testing_server import FakeChatServer
from hetnet_uav.cognition.transcript import (
    TranscriptWriter,
    read_transcript,
    rollback_transcript,
    segment_path,
    segments,
    transcript_bytes,
)
from hetnet_uav.cognition.wrapper import CognitiveSwarmEnv
from cognition_helpers import cfg_for
from test_cognition_replay import _moving_env, _trajectory, _varied_responder


def _rec(i: int) -> dict:
    # a prompt-like payload: the constant part is what gzip removes
    return {"tier": "edge", "caller": i % 7, "sim_time_s": i * 0.05, "prompt": "[Role]: constant text " * 20 + str(i),
            "prompt_sha256": f"{i:064x}", "answer": f"[{i % 3}, 1, 1]"}


def _line_bytes(i: int) -> int:
    return len((json.dumps(_rec(i), ensure_ascii=False) + "\n").encode())


def _split(start: int, stop: int, cap: int, active: int = 0) -> tuple[list[list[int]], list[int]]:
    """The rotation rule by hand: a segment closes at the first record that takes the active
    file to ``cap`` bytes or more. -> (records of each closed segment, records still active)."""
    segs, cur, size = [], [], active
    for i in range(start, stop):
        cur.append(i)
        size += _line_bytes(i)
        if size >= cap:
            segs.append(cur)
            cur, size = [], 0
    return segs, cur


def test_rotation_keeps_every_record_in_order_and_bounds_the_active_file(tmp_path):
    path = tmp_path / "llm_transcript.jsonl"
    cap = 5 * _line_bytes(0)  # about five records per segment
    w = TranscriptWriter(path, segment_bytes=cap)
    for i in range(53):
        w.write(_rec(i))  # flush=True: may rotate after each record
    w.close()
    segs = segments(path)
    want, active = _split(0, 53, cap)
    assert len(segs) == len(want) >= 8 and all(p.name.endswith(".jsonl.gz") for p in segs)
    assert segs[0].name == "llm_transcript.00000.jsonl.gz" and segs[-1] == segment_path(path, len(segs) - 1)
    for seg, ids in zip(segs, want):
        with gzip.open(seg, "rt") as fh:
            assert [json.loads(x)["sim_time_s"] for x in fh] == [i * 0.05 for i in ids]
    assert [r["sim_time_s"] for r in read_transcript(path)] == [i * 0.05 for i in range(53)]
    assert path.stat().st_size == sum(_line_bytes(i) for i in active) < cap
    raw = sum(_line_bytes(i) for i in range(53))
    assert transcript_bytes(path) < raw / 3  # the repeated text compresses away


def test_a_new_writer_appends_after_existing_segments(tmp_path):
    path = tmp_path / "llm_transcript.jsonl"
    cap = 3 * _line_bytes(0)
    for start in (0, 10):  # train, then eval: two writers append to one transcript
        w = TranscriptWriter(path, segment_bytes=cap)
        for i in range(start, start + 10):
            w.write(_rec(i))
        w.close()
    assert [r["caller"] for r in read_transcript(path)] == [i % 7 for i in range(20)]
    first, active = _split(0, 10, cap)
    second, _ = _split(10, 20, cap, active=sum(_line_bytes(i) for i in active))
    assert len(segments(path)) == len(first) + len(second) >= 5


def test_old_single_file_transcripts_read_as_before(tmp_path):
    path = tmp_path / "llm_transcript.jsonl"
    path.write_text("".join(json.dumps(_rec(i)) + "\n" for i in range(4)) + '{"truncated')
    assert [r["caller"] for r in read_transcript(path)] == [0, 1, 2, 3]
    w = TranscriptWriter(path, segment_bytes=0)  # 0: never rotates
    for i in range(4, 40):
        w.write(_rec(i))
    w.close()
    assert segments(path) == [] and len(list(read_transcript(path))) == 39


def test_a_rotation_killed_before_compression_loses_and_repeats_nothing(tmp_path):
    path = tmp_path / "llm_transcript.jsonl"
    w = TranscriptWriter(path, segment_bytes=0)
    for i in range(6):
        w.write(_rec(i))
    w.close()
    path.rename(segment_path(path, 0, compressed=False))  # killed right after the rename
    (tmp_path / "llm_transcript.00000.jsonl.gz.tmp-1").write_bytes(b"\x1f\x8b half")  # and a torn temp file
    assert [r["caller"] for r in read_transcript(path)] == [i % 7 for i in range(6)]
    w = TranscriptWriter(path)  # the next writer finishes the compression
    w.write(_rec(6))
    w.close()
    assert [p.name for p in segments(path)] == ["llm_transcript.00000.jsonl.gz"]
    assert not segment_path(path, 0, compressed=False).exists()
    assert [r["caller"] for r in read_transcript(path)] == [i % 7 for i in range(7)]


def test_a_segment_compressed_between_listing_and_reading_is_read_from_its_gz(tmp_path, monkeypatch):
    """The writer's gzip thread may replace ``x.00000.jsonl`` by ``x.00000.jsonl.gz`` after a
    reader listed the segments and before it opened them (a checkpoint reads the transcript
    while the thread runs): the reader then reads the ``.gz``, and loses nothing."""
    import hetnet_uav.cognition.transcript as transcript

    path = tmp_path / "llm_transcript.jsonl"
    w = TranscriptWriter(path, segment_bytes=0)
    for i in range(6):
        w.write(_rec(i))
    w.close()
    plain = segment_path(path, 0, compressed=False)
    path.rename(plain)
    listed = segments(path)
    assert listed == [plain]  # listed before the compression ...
    transcript._compress_segment(plain)  # ... which finishes before the open
    assert not plain.exists()
    monkeypatch.setattr(transcript, "segments", lambda _p: listed)
    assert [r["caller"] for r in read_transcript(path)] == [i % 7 for i in range(6)]
    plain.with_name(plain.name + ".gz").unlink()  # gone from both forms: a clear error, not an empty read
    with pytest.raises(FileNotFoundError):
        list(read_transcript(path))


@pytest.mark.parametrize("rotations_after_checkpoint", [0, 1, 4])
def test_rollback_cuts_back_to_the_checkpoint_across_rotations(tmp_path, rotations_after_checkpoint):
    path = tmp_path / "llm_transcript.jsonl"
    cap = 4 * _line_bytes(0)
    w = TranscriptWriter(path, segment_bytes=cap)
    for i in range(10):
        w.write(_rec(i))
    pos = w.position()
    closed, active = _split(0, 10, cap)
    assert pos == {"bytes": sum(_line_bytes(i) for i in active), "segments": len(closed)} and active
    n = 10
    while len(segments(path)) < len(closed) + rotations_after_checkpoint or n < 11:
        w.write(_rec(n))
        n += 1
    w.close()
    rollback_transcript(path, pos)
    kept = [r["caller"] for r in read_transcript(path)]
    assert kept == [i % 7 for i in range(10)]
    assert len(segments(path)) == len(closed) and path.stat().st_size == pos["bytes"]
    rollback_transcript(path, pos)  # a resume killed half-way repeats it: same result
    assert [r["caller"] for r in read_transcript(path)] == kept
    w = TranscriptWriter(path, segment_bytes=cap)  # the resumed run appends after the checkpoint
    w.write(_rec(99))
    w.close()
    assert [r["caller"] for r in read_transcript(path)] == kept + [99 % 7]


def test_rollback_of_a_checkpoint_written_before_rotation_existed(tmp_path):
    path = tmp_path / "llm_transcript.jsonl"
    path.write_text("".join(json.dumps(_rec(i)) + "\n" for i in range(5)))
    rollback_transcript(path, {"bytes": sum(_line_bytes(i) for i in range(3))})  # no "segments" key
    assert [r["caller"] for r in read_transcript(path)] == [0, 1, 2]
    rollback_transcript(path, None)  # no transcript recorded: untouched
    assert len(list(read_transcript(path))) == 3


def test_replay_from_a_rotated_transcript_and_from_its_single_file_form(tmp_path):
    """A run recorded with a tiny segment size replays exactly, from the rotated files and
    from the same records in one old-style plain file."""
    rec_dir = tmp_path / "rec"
    with FakeChatServer(_varied_responder, latency_s=0.005) as server:
        cfg = cfg_for("llm=openai", f"llm.edge.base_url={server.base_url}", f"llm.haps.base_url={server.base_url}",
                      "llm.edge.max_retries=0", "cognition.transcript_segment_mb=0.004", num_uavs=4)
        env = _moving_env()
        w = CognitiveSwarmEnv(env, cfg, rec_dir)
        recorded, rec_dirs = _trajectory(w, env, 230)
        w.close()
    transcript = rec_dir / "llm_transcript.jsonl"
    records = list(read_transcript(transcript))
    assert len(segments(transcript)) >= 3 and len(records) == w.totals["edge_calls"] + w.totals["haps_calls"]
    plain = tmp_path / "old" / "llm_transcript.jsonl"
    plain.parent.mkdir()
    plain.write_text("".join(json.dumps(r, ensure_ascii=False) + "\n" for r in records))
    for i, source in enumerate((transcript, plain)):
        cfg_r = cfg_for("llm=replay", f"llm.edge.transcript={source}", f"llm.haps.transcript={source}", num_uavs=4)
        env_r = _moving_env()
        w_r = CognitiveSwarmEnv(env_r, cfg_r, tmp_path / f"rep{i}")
        replayed, rep_dirs = _trajectory(w_r, env_r, 230)
        w_r.close()
        np.testing.assert_array_equal(replayed, recorded)
        assert rep_dirs == rec_dirs and w_r.totals["edge_failures"] == w.totals["edge_failures"]


def test_a_killed_run_resumes_with_one_history_across_rotations(tmp_path, monkeypatch):
    """run_experiment with a tiny segment size, killed at its third checkpoint: the resume drops
    the records after the second one even though rotations happened in between."""
    from hetnet_uav.config import compose
    from hetnet_uav.experiment.checkpoint import Checkpointer
    from hetnet_uav.experiment.runner import run_experiment
    from test_reliability_checkpoint import TINY, Killed

    hier = TINY + ["method=hier_llm", "cognition.trigger=always", "cognition.transcript_segment_mb=0.002"]
    run_dir = tmp_path / "run"
    seen = {"n": 0}

    def kill_third(self, name):
        if name == "model":
            seen["n"] += 1
            if seen["n"] == 2:
                seen["records_at_second"] = len(list(read_transcript(run_dir / "llm_transcript.jsonl")))
            if seen["n"] == 3:
                raise Killed("third checkpoint")

    monkeypatch.setattr(Checkpointer, "_stage", kill_third)
    with pytest.raises(Killed):
        run_experiment(compose(hier), run_dir)
    meta = json.loads((run_dir / "checkpoint.json").read_text())
    pos = meta["outputs"]["llm_transcript.jsonl"]
    transcript = run_dir / "llm_transcript.jsonl"
    assert len(segments(transcript)) > pos["segments"] > 0  # rotated before and after the checkpoint
    before = list(read_transcript(transcript))
    at_checkpoint = seen["records_at_second"]
    assert len(before) > at_checkpoint
    monkeypatch.setattr(Checkpointer, "_stage", lambda self, name: None)
    run_experiment(compose(hier + ["resume=true"]), run_dir)
    after = list(read_transcript(transcript))
    assert after[:at_checkpoint] == before[:at_checkpoint]  # the kept history, unchanged
    resumed = [r["session"] for r in after[at_checkpoint:]]
    assert resumed and before[at_checkpoint - 1]["session"] not in resumed  # nothing of the killed stretch


def test_tier_counts_of_a_transcript_and_of_its_records_after_a_position(tmp_path):
    """Calls and failures per tier, of every record and of those after a checkpoint's position,
    across rotations: what an evaluation added after training's last checkpoint."""
    from hetnet_uav.cognition.transcript import tier_counts

    path = tmp_path / "llm_transcript.jsonl"
    w = TranscriptWriter(path, segment_bytes=300)
    tiers = ["edge", "haps", "edge", "edge"]
    for i in range(10):
        w.write({"tier": tiers[i % 4], "failure": i % 3 == 0, "i": i})
    pos = w.position()
    for i in range(10, 25):
        w.write({"tier": tiers[i % 4], "failure": i % 3 == 0, "i": i})
    w.close()
    assert len(segments(path)) >= 3

    def by_hand(lo):
        out = {}
        for i in range(lo, 25):
            c = out.setdefault(tiers[i % 4], {"calls": 0, "failures": 0})
            c["calls"] += 1
            c["failures"] += int(i % 3 == 0)
        return out

    assert tier_counts(path) == by_hand(0)
    # records 10..24: haps 13, 17, 21 (21 failed), the other 12 edge (12, 15, 18, 24 failed)
    assert tier_counts(path, after=pos) == by_hand(10) == {"edge": {"calls": 12, "failures": 4},
                                                         "haps": {"calls": 3, "failures": 1}}
