"""``uav-hier eval`` in another setting (issue 31, item 5): an override of the setting is applied and
recorded in its own ``eval_<slug>.csv`` + ``eval_<slug>.yaml``, or refused with one line (exit 2)
when it changes the network's input or output; never ignored."""

from __future__ import annotations

import pandas as pd
import pytest
from omegaconf import OmegaConf

from hetnet_uav.cli.main import EXIT_USER_ERROR, main

#: a small policy, trained with the shield off (whatever the default), B = 4 towers
TRAIN = ["train=smoke", "scenario.num_uavs=5", "scenario.num_tbs=4", "scenario.t_max_s=4",
         "train.progress=none", "train.tensorboard=false", "train.total_uav_steps=600",
         "train.checkpoint_every_uav_steps=300",
         "train.eval_seeds=[7]", "train.eval_duration_s=4", "learner.net_arch=[16]", "learner.batch_size=16",
         "learner.learning_starts=100", "learner.buffer_size=2000", "learner.shield.enabled=false"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    run = tmp_path_factory.mktemp("eval_setting") / "run"
    assert main(["train", *TRAIN, f"hydra.run.dir={run}"]) == 0
    return run


def _sidecar(run, stem):
    return OmegaConf.to_container(OmegaConf.load(run / f"{stem}.yaml"))


def test_shield_on_and_off_and_another_m_are_applied_and_recorded(run, capsys):
    own = (run / "eval.csv").read_bytes()
    crowd = "scenario.num_uavs=30"  # a crowd: the shield has neighbours to keep apart
    assert main(["eval", f"run_dir={run}", crowd, "learner.shield.enabled=true"]) == 0
    assert main(["eval", f"run_dir={run}", crowd, "learner.shield.enabled=false"]) == 0
    out = capsys.readouterr().out
    on_stem, off_stem = "eval_scenario.num_uavs-30_learner.shield.enabled-true", \
        "eval_scenario.num_uavs-30_learner.shield.enabled-false"
    assert f"wrote {run / (on_stem + '.csv')}" in out
    assert (run / "eval.csv").read_bytes() == own  # the training run's own evaluation is not mixed
    on, off = pd.read_csv(run / f"{on_stem}.csv"), pd.read_csv(run / f"{off_stem}.csv")
    assert set(on.num_uavs) == {30} and set(off.num_uavs) == {30} and len(on) >= 30 and len(off) >= 30
    s_on, s_off = _sidecar(run, on_stem), _sidecar(run, off_stem)
    assert s_on["overrides"] == [crowd, "learner.shield.enabled=true"]
    assert s_on["changed"] == {"scenario.num_uavs": {"trained": 5, "eval": 30},
                               "learner.shield.enabled": {"trained": False, "eval": True}}
    assert s_off["changed"] == {"scenario.num_uavs": {"trained": 5, "eval": 30}}  # the shield was off already
    # the shield acted: one decision per UAV-step of the windows (30 UAVs x 80 steps at least), some replaced
    assert s_on["shield"]["decisions"] >= 30 * 80 and s_on["shield"]["replaced"] > 0
    assert s_off["shield"] is None
    cols = ["uav", "survival_steps", "final_dist_m", "handovers", "collision"]
    assert not on[cols].reset_index(drop=True).equals(off[cols].reset_index(drop=True))  # other flights
    assert on.collision.sum() <= off.collision.sum()


def test_an_llm_backend_for_the_tiers_is_applied_and_recorded(run):
    # a DDQN run has no tier that calls it: the evaluation runs, and records what it was given
    assert main(["eval", f"run_dir={run}", "llm=openai", "llm.edge.base_url=http://127.0.0.1:9/v1"]) == 0
    side = _sidecar(run, "eval_llm-openai_llm.edge.base_url-http-127.0.0.1-9-v1")
    assert side["changed"]["llm.edge.backend"] == {"trained": "rule", "eval": "openai"}
    assert side["changed"]["llm.edge.base_url"]["eval"] == "http://127.0.0.1:9/v1"
    assert side["changed"]["llm.haps.backend"]["eval"] == "openai"


@pytest.mark.parametrize("override, key", [
    ("scenario.num_tbs=2", "scenario.num_tbs=2"),  # N nodes: the observation and the action count change
    ("env.observation.num_neighbours=1", "env.observation.num_neighbours"),
    ("learner.net_arch=[32]", "learner.net_arch"),
    ("method=hier_llm", "method."),
    ("train.total_uav_steps=5", "train.total_uav_steps"),
])
def test_an_override_that_cannot_apply_is_refused_in_one_line(run, capsys, override, key):
    before = sorted(p.name for p in run.iterdir())
    assert main(["eval", f"run_dir={run}", override]) == EXIT_USER_ERROR
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if "eval cannot apply" in ln]
    assert len(lines) == 1 and key in lines[0], err
    assert sorted(p.name for p in run.iterdir()) == before  # nothing written


def test_the_evaluation_knobs_still_go_to_eval_csv(run):
    assert main(["eval", f"run_dir={run}", "train.eval_seeds=[8]", "train.eval_duration_s=2"]) == 0
    ev = pd.read_csv(run / "eval.csv")
    assert set(ev.seed) == {8}


def test_cognition_overrides_reach_the_tiers_of_a_hierarchical_run(tmp_path, capsys):
    run = tmp_path / "hier"
    assert main(["train", *TRAIN, "method=hier_llm", f"hydra.run.dir={run}"]) == 0
    transcript = (run / "llm_transcript.jsonl").read_bytes()
    capsys.readouterr()
    # the trained run asks the edge LLM on its threshold trigger; "always" asks it every T_LLM
    assert main(["eval", f"run_dir={run}", "cognition.trigger=always"]) == 0
    out = capsys.readouterr().out
    own, other = pd.read_csv(run / "eval.csv"), pd.read_csv(run / "eval_cognition.trigger-always.csv")
    assert other.llm_calls.sum() > own.llm_calls.sum()
    counts = f"{other.llm_failures.sum()}/{other.llm_calls.sum()}"
    assert f"edge-LLM failures/calls in this evaluation: {counts}" in out
    assert _sidecar(run, "eval_cognition.trigger-always")["changed"] == {
        "cognition.trigger": {"trained": "threshold", "eval": "always"}}
    assert (run / "llm_transcript.jsonl").read_bytes() == transcript  # the run's history is not appended to
