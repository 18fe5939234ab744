"""Invalid sim configs fail with one clear line naming the field (no traceback text)."""

from __future__ import annotations

import pytest

from hetnet_uav.config import ConfigError, compose, one_line_error
from hetnet_uav.sim.airframe import Airframe


def _message(overrides):
    with pytest.raises(Exception) as info:
        cfg = compose(overrides)
        Airframe.from_config(cfg.physics)  # the URDF cross-check happens when the sim is built
    msg = one_line_error(info.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


@pytest.mark.parametrize("overrides, field, allowed", [
    (["scenario.num_uavs=0"], "scenario.num_uavs", ">= 1"),
    (["physics.dt_s=-0.05"], "physics.dt_s", "> 0.0"),
    (["physics.substeps=0"], "physics.substeps", ">= 1"),
    (["physics.unknown_knob=3"], "physics.unknown_knob", "known keys of physics"),
    (["scenario.num_uavs=many"], "scenario.num_uavs", "could not be converted"),
    (["physics.controller.mode=teleport"], "physics.controller.mode", "'rpm_pattern'"),
    (["cognition.t_llm_s=0.5", "cognition.t_edge_s=0.6"], "cognition.t_llm_s", "T_LLM > t_edge"),
    (["scenario.max_altitude_m=400"], "scenario.max_altitude_m", "airspace height"),
    (["physics.mass_kg=2.0"], "physics.mass_kg", "mass of the URDF"),
])
def test_invalid_config_fails_in_one_line(overrides, field, allowed):
    msg = _message(overrides)
    assert msg.startswith("config error:")
    assert field in msg and allowed in msg, msg


def test_mass_mismatch_is_a_config_error_from_the_swarm_too():
    from hetnet_uav.sim.swarm import QuadSwarm

    cfg = compose(["physics.mass_kg=1.4"])
    with pytest.raises(ConfigError, match=r"physics.mass_kg=1.4 .*1.5 kg"):
        QuadSwarm(cfg.physics, cfg.scenario, seed=0)


def test_unknown_backend_and_missing_optional_backend_are_one_line(monkeypatch):
    import sys

    from hetnet_uav.sim.backends import BackendUnavailable, make_backend

    msg = _message(["physics=warp"])
    assert "physics/warp" in msg and "dyn" in msg
    cfg = compose(["physics=gpd"])
    af = Airframe.from_config(cfg.physics)
    monkeypatch.setitem(sys.modules, "hetnet_uav.sim.backends.gpd", None)  # import now fails
    with pytest.raises(BackendUnavailable) as info:
        make_backend(cfg.physics, af, 2)
    assert "\n" not in str(info.value) and "pip install" in str(info.value) and "gym-pybullet-drones" in str(info.value)
