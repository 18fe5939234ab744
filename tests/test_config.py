"""The config tree: Table I values in exactly one YAML place, validation in one line."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from hetnet_uav.config import ConfigError, compose, conf_dir, one_line_error

CONF = conf_dir()

# (dotted key in the composed config, Table I value, symbol/word that must be in the comment)
TABLE_I = [
    ("scenario.airspace_size_m", [1000.0, 1000.0, 300.0], "airspace"),
    ("physics.mass_kg", 1.5, "M_u"),
    ("scenario.d_safe_m", 5.0, "d_safe"),
    ("physics.gravity_mps2", 9.81, "g"),
    ("physics.dt_s", 0.05, "T_fast"),
    ("scenario.num_tbs", 4, "B"),
    ("radio.haps.altitude_m", 20000.0, "20 km"),
    ("radio.haps.carrier_hz", 2.0e9, "2.0 GHz"),
    ("radio.tbs.carrier_hz", 2.1e9, "2.1 GHz"),
    ("radio.haps.bandwidth_hz", 20.0e6, "B_c"),
    ("radio.haps.capacity_bps", 100.0e6, "C_max^HAPS"),
    ("radio.haps.tx_power_dbm", 40.0, "P_c"),
    ("radio.tbs.peak_gain_dbi", 8.0, "G_max"),
    ("radio.haps.quota", 5, "Q_c"),
    ("radio.channel.eta_los", 2.0, "eta_LoS"),
    ("radio.channel.eta_nlos", 3.5, "eta_NLoS"),
    ("radio.channel.rician_k_db", 15.0, "K"),
    ("radio.channel.noise_psd_dbm_hz", -174.0, "N_0"),
    ("radio.handover_penalty_mbps", 5.0, "gamma"),
    ("cognition.t_haps_s", 5.0, "T_HAPS"),
    ("cognition.t_llm_s", 1.0, "T_LLM"),
    ("cognition.t_edge_s", 0.6, "t_edge"),
    ("cognition.t_cloud_s", 2.55, "t_cloud"),
    ("cognition.rho_thresh", -10.0, "rho_thresh"),
    ("cognition.memory_k", 5, "K"),
    ("env.reward.crash_penalty", -100.0, "rho_crash"),
    ("env.reward.haps_eta", [1.0, 50.0], "eta"),
    ("env.reward.alpha", [1.0, 0.1, 0.2], "alpha"),
    ("env.reward.energy_penalty", 0.1, "lambda"),
    ("learner.learning_rate", 1e-4, "learning rate"),
    ("learner.gamma", 0.99, "gamma_d"),
    ("learner.target_update_interval", 500, "target update"),
]

YAML_LINE = re.compile(r"^\s*(?P<key>[A-Za-z_][\w]*)\s*:\s*(?P<value>[^#\n]*?)\s*(#\s*(?P<comment>.*))?$")


def _yaml_assignments(leaf: str) -> list[tuple[Path, str, str]]:
    """Every literal (non-interpolated) assignment of ``leaf`` in the default config tree."""
    out = []
    for path in CONF.rglob("*.yaml"):
        rel = path.relative_to(CONF).parts
        if rel[0] in ("exp", "hydra"):  # sweeps repeat values by design
            continue
        for line in path.read_text().splitlines():
            m = YAML_LINE.match(line)
            if m and m.group("key") == leaf and m.group("value") and "${" not in m.group("value"):
                out.append((path, m.group("value"), m.group("comment") or ""))
    return out


@pytest.fixture(scope="module")
def default_cfg():
    return compose()


@pytest.mark.parametrize("key,value,symbol", TABLE_I, ids=[k for k, _, _ in TABLE_I])
def test_table_i_value_is_the_default(default_cfg, key, value, symbol):
    got = OmegaConf.select(default_cfg, key)
    got = OmegaConf.to_object(got) if not isinstance(got, (int, float)) else got
    assert got == pytest.approx(value)


@pytest.mark.parametrize("key,value,symbol", TABLE_I, ids=[k for k, _, _ in TABLE_I])
def test_table_i_value_lives_in_exactly_one_yaml_line_with_its_symbol(key, value, symbol):
    leaf = key.split(".")[-1]
    sites = [s for s in _yaml_assignments(leaf) if _same_value(s[1], value)]
    assert len(sites) == 1, f"{key}={value} is set in {len(sites)} places: {[str(s[0]) for s in sites]}"
    assert symbol in sites[0][2], f"{sites[0][0]}: comment of {leaf} should name {symbol!r}"


def _same_value(text: str, value) -> bool:
    try:
        parsed = OmegaConf.create({"v": OmegaConf.create(f"v: {text}").v}).v
        parsed = OmegaConf.to_object(parsed) if not isinstance(parsed, (int, float, str)) else parsed
        if isinstance(value, list):
            return [float(x) for x in parsed] == pytest.approx(value)
        return float(parsed) == pytest.approx(value)
    except Exception:
        return False


def test_every_group_option_composes():
    for group in ("scenario", "physics", "radio", "env", "method", "learner", "cognition", "train"):
        for option in sorted((CONF / group).glob("*.yaml")):
            if option.stem == "base":
                continue
            # method=ddqn (the default) gives its learner a motion branch that only DDQN has
            extra = ["method=envelope"] if (group, option.stem) == ("learner", "envelope") else []
            compose([f"{group}={option.stem}"] + extra)


@pytest.mark.parametrize(
    "override,field,allowed",
    [
        ("scenario.num_uavs=0", "scenario.num_uavs", ">= 1"),
        ("physics.dt_s=-0.05", "physics.dt_s", "> 0.0"),
        ("scenario.num_uavs=ten", "scenario.num_uavs", ">= 1"),
        ("scenario.nonsense=3", "scenario.nonsense", "known keys of scenario"),
        ("cognition.t_llm_s=0.5", "cognition.t_llm_s", "t_edge"),
        ("cognition.t_haps_s=2.0", "cognition.t_haps_s", "t_cloud"),
        ("radio.tbs.layout=hexagon", "radio.tbs.layout", "one of"),
        ("scenario.airspace_size_m=[1000,1000]", "scenario.airspace_size_m", "3 elements"),
        ("llm=replay", "llm.edge.transcript", "llm_transcript.jsonl"),
    ],
)
def test_invalid_values_fail_in_one_line_naming_field_and_range(override, field, allowed):
    with pytest.raises(Exception) as info:
        compose([override])
    line = one_line_error(info.value)
    assert "\n" not in line
    assert field in line and allowed in line


def test_config_error_is_a_value_error_with_fields():
    with pytest.raises(ConfigError) as info:
        compose(["scenario.num_tbs=-1"])
    assert info.value.key == "scenario.num_tbs" and info.value.value == -1


@pytest.mark.parametrize(
    "args,needle",
    [
        (["train", "scenario.num_uavs=0"], "scenario.num_uavs=0 is not allowed; allowed: >= 1"),
        (["train", "-m", "scenario.num_uavs=5,0"], "scenario.num_uavs=0"),
        (["train", "physics.dt_s=-1"], "physics.dt_s=-1.0 is not allowed"),
        (["train", "cognition.t_llm_s=0.6"], "T_LLM > t_edge"),
        (["train", "scenario.foo=1"], "scenario.foo"),
        (["train", "physics=warp"], "physics/warp"),
        (["train", "+physics.warp_drive=1"], "physics.warp_drive"),
        (["train", "physics.mass_kg=2.0"], "mass of the URDF"),
    ],
)
def test_cli_reports_bad_config_in_one_line_without_traceback(tmp_path, args, needle):
    proc = subprocess.run([sys.executable, "-m", "hetnet_uav", *args], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    err_lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(err_lines) == 1, proc.stderr
    assert needle in err_lines[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "outputs").exists(), "no run directory for an invalid config"


def test_cli_lists_commands_and_hydra_features(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hetnet_uav", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    for cmd in ("train", "eval", "figures", "bench", "render"):
        assert cmd in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "hetnet_uav", "train", "--cfg", "job", "scenario.num_uavs=7"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert OmegaConf.create(proc.stdout).scenario.num_uavs == 7
    proc = subprocess.run([sys.executable, "-m", "hetnet_uav", "frobnicate"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "unknown command" in proc.stderr
