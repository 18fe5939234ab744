"""One footing: the learned methods differ only in what the paper says they differ in.

ddqn, edge_only, haps_only and hier_llm are one learner (Double DQN) with the cognitive tiers
switched on or off; every resolved key outside ``method.*`` (the tier switches and the name)
must be equal, and the tiers' own groups (``cognition``, ``llm``) are composed for all of them
alike. Envelope shares the environment: observation, reward, scenario, radio and physics.
The paper's setting has no separation shield (our extension, ``learner.shield.enabled``).
"""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from hetnet_uav.config import compose

DDQN_FAMILY = ("ddqn", "edge_only", "haps_only", "hier_llm")
TIERS = {"ddqn": (False, False), "edge_only": (True, False), "haps_only": (False, True), "hier_llm": (True, True)}


def _flat(node, prefix=""):
    out = {}
    for key, value in node.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat(value, name + "."))
        else:
            out[name] = value
    return out


def _resolved(method: str, extra=()) -> dict:
    cfg = compose([f"method={method}", *extra])
    return _flat(OmegaConf.to_container(cfg, resolve=True))


def _differences(a: dict, b: dict, skip=("method.",)) -> dict:
    keys = (set(a) | set(b))
    return {k: (a.get(k), b.get(k)) for k in sorted(keys)
            if not k.startswith(skip) and a.get(k, "<absent>") != b.get(k, "<absent>")}


@pytest.mark.parametrize("method", DDQN_FAMILY[1:])
def test_ddqn_family_differs_only_in_the_tier_switches(method):
    base, other = _resolved("ddqn"), _resolved(method)
    assert _differences(base, other) == {}, f"method={method} differs from ddqn outside method.*"
    assert (other["method.edge_llm"], other["method.haps_llm"]) == TIERS[method]
    assert {k for k in other if k.startswith("method.")} == {k for k in base if k.startswith("method.")}


@pytest.mark.parametrize("scenario", [["scenario.num_uavs=5"], ["scenario.num_tbs=0"], ["train=paper"]])
def test_one_footing_holds_in_other_scenarios(scenario):
    base = _resolved("ddqn", scenario)
    for method in DDQN_FAMILY[1:]:
        assert _differences(base, _resolved(method, scenario)) == {}, method


def test_the_comparison_catches_a_method_specific_key(tmp_path):
    """The check itself can fail: a learner key given to one method shows up."""
    base = _resolved("ddqn")
    tuned = _resolved("hier_llm", ["learner.tele_hysteresis=0.4"])
    assert _differences(base, tuned) == {"learner.tele_hysteresis": (0.2, 0.4)}


def test_envelope_shares_the_environment_and_the_training_budget():
    ddqn, env = _resolved("ddqn"), _resolved("envelope")
    shared = ("env.", "scenario.", "radio.", "physics.", "train.", "cognition.", "llm.")
    diff = {k: v for k, v in _differences(ddqn, env).items() if k.startswith(shared)}
    assert diff == {}
    assert env["env.observation.target_boundary"] and env["env.observation.neighbour_approach"]


@pytest.mark.parametrize("method", DDQN_FAMILY + ("envelope",))
def test_paper_setting_has_no_shield(method):
    assert _resolved(method)["learner.shield.enabled"] is False
