"""Progress display: log lines off a TTY, a rich bar on one; running means over the last flights."""

from __future__ import annotations

import io

import pytest

from hetnet_uav.experiment.progress import ProgressReporter, RunningStats


def test_running_stats_window_means():
    s = RunningStats(window=2)
    s.add([{"transport_reward": 1.0, "survival_steps": 10}, {"transport_reward": 3.0, "survival_steps": 20},
           {"transport_reward": 5.0, "survival_steps": 40, "collision": 1}])
    m = s.means()
    assert s.episodes == 3
    assert m["transport_reward"] == pytest.approx(4.0)  # last two: (3 + 5) / 2
    assert m["survival_steps"] == pytest.approx(30.0)
    assert m["collision"] == pytest.approx(1.0)
    assert "3 ep" in s.summary() and "tran=4" in s.summary()


def test_auto_mode_logs_plain_lines_when_not_a_tty():
    out = io.StringIO()
    stats = RunningStats()
    stats.add([{"transport_reward": 2.0}])
    with ProgressReporter(1000, mode="auto", log_every_s=1e9, stream=out) as rep:
        assert rep.mode == "log"
        rep.update(500, stats, force=True)
        rep.update(600, stats)  # within log_every_s: no line
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 and "500/1000 UAV steps (50.0%" in lines[0] and "tran=2" in lines[0]


def test_bar_mode_renders_with_rich():
    out = io.StringIO()
    stats = RunningStats()
    with ProgressReporter(100, mode="bar", stream=out, title="train ddqn") as rep:
        rep.update(100, stats, force=True)
    assert "train ddqn" in out.getvalue()


def test_none_mode_is_silent():
    out = io.StringIO()
    with ProgressReporter(10, mode="none", stream=out) as rep:
        rep.update(10, RunningStats(), force=True)
        rep.message("hello")
    assert out.getvalue() == ""
