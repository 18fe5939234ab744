"""Range and cross-field validation of a composed config, with one-line errors."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterator

from omegaconf import DictConfig, ListConfig, OmegaConf

from .errors import UserError
from .fields import describe_range
from .root import RootConfig

#: Lowest accepted HAPS altitude [m]: a stratospheric platform far above the masts (~25 m) and the
#: UAV corridor (<= the airspace height); the paper's HAPS is at 20 km.
HAPS_MIN_ALTITUDE_M = 1000.0


class ConfigError(UserError, ValueError):
    """A config value outside its allowed range. ``str(err)`` is one line."""

    def __init__(self, key: str, value: Any, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"config error: {key}={value!r} is not allowed; allowed: {allowed}")


def _walk(schema: type, node: Any, prefix: str) -> Iterator[tuple[str, Any, dict, Any]]:
    """Yield (full_key, value, range metadata, field type) for every dataclass field."""
    if isinstance(node, DictConfig):
        known = {f.name for f in dataclasses.fields(schema)}
        for extra in sorted(set(node.keys()) - known):  # e.g. added with Hydra's '+key=value'
            raise ConfigError(f"{prefix}{extra}", node.get(extra), "no such key; known keys: " + ", ".join(sorted(known)))
    for f in dataclasses.fields(schema):
        key = f"{prefix}{f.name}"
        value = node.get(f.name) if isinstance(node, DictConfig) else getattr(node, f.name, None)
        ftype = f.type if not isinstance(f.type, str) else _resolve(schema, f.type)
        if dataclasses.is_dataclass(ftype) and value is not None:
            yield from _walk(ftype, value, key + ".")
            continue
        yield _source_key(node, f.name, key), value, dict(f.metadata), ftype


def _source_key(node: Any, name: str, key: str) -> str:
    """The key a bad value was written to: ``radio.tbs.quota: ${radio.haps.quota}`` is named
    ``radio.haps.quota`` (the one the user set), not the interpolating ``radio.tbs.quota``."""
    import re

    if not isinstance(node, DictConfig) or not OmegaConf.is_interpolation(node, name):
        return key
    raw = str(node._get_node(name)._value())  # the "${...}" text of the interpolation
    m = re.fullmatch(r"\$\{([A-Za-z_][\w.]*)\}", raw)
    return m.group(1) if m else key


def _resolve(schema: type, name: str) -> Any:
    import sys
    import typing

    module = sys.modules[schema.__module__]
    try:
        hints = typing.get_type_hints(schema, vars(module))
    except Exception:  # pragma: no cover - only unresolvable annotations
        return None
    for f in dataclasses.fields(schema):
        if f.type == name:
            return hints.get(f.name)
    return None


def _check_value(key: str, value: Any, meta: dict) -> None:
    if value is None:
        return
    is_list = isinstance(value, (list, tuple, ListConfig))
    values = list(value) if is_list else [value]
    shown = OmegaConf.to_object(value) if isinstance(value, ListConfig) else value
    if not meta.get("allow_inf"):  # every number is finite: inf would only fail at run time (or never end)
        for v in values:
            if isinstance(v, float) and math.isinf(v):
                allowed = describe_range(meta) if meta else "any value of the declared type"
                raise ConfigError(key, shown, f"{allowed}; finite (inf is not a usable value here)"
                                  if allowed != "any value of the declared type" else "a finite number")
    if not meta:
        return
    allowed = describe_range(meta)
    if "choices" in meta and any(v not in meta["choices"] for v in values):  # a list: each item
        raise ConfigError(key, shown, allowed + (" (each item)" if is_list else ""))
    if "length" in meta and is_list and len(values) != meta["length"]:
        raise ConfigError(key, shown, allowed)
    if "min_length" in meta and is_list and len(values) < meta["min_length"]:
        raise ConfigError(key, shown, allowed)
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        bad = (
            math.isnan(v)
            or ("ge" in meta and v < meta["ge"])
            or ("gt" in meta and v <= meta["gt"])
            or ("le" in meta and v > meta["le"])
            or ("lt" in meta and v >= meta["lt"])
        )
        if bad:
            raise ConfigError(key, shown, allowed)


def _whole_steps(interval_s: float, dt_s: float) -> bool:
    """``interval_s`` is a whole number (>= 1) of control steps ``dt_s`` (the scheduler's rule)."""
    n = int(round(interval_s / dt_s))
    return n >= 1 and abs(n * dt_s - interval_s) <= 1e-6 * max(1.0, interval_s)


def check_device(device: str) -> None:
    """``train.device`` names a device this machine has (``cuda`` without CUDA is an error, not a CPU run)."""
    dev = str(device)
    if dev in ("cpu", "auto"):
        return
    allowed = "'cpu', 'auto', 'cuda', 'cuda:<index>' or 'mps', of a device this machine has"
    if not (dev == "cuda" or dev == "mps" or (dev.startswith("cuda:") and dev[5:].isdigit())):
        raise ConfigError("train.device", dev, allowed)
    import torch

    if dev == "mps":
        mps = getattr(torch.backends, "mps", None)
        if mps is None or not mps.is_available():
            raise ConfigError("train.device", dev, "'cpu' or 'auto' (no MPS device on this machine)")
        return
    if not torch.cuda.is_available():
        raise ConfigError("train.device", dev, "'cpu' or 'auto' (no CUDA device on this machine: "
                                               "torch.cuda.is_available() is False)")
    index = int(dev[5:]) if ":" in dev else 0
    if index >= torch.cuda.device_count():
        raise ConfigError("train.device", dev, f"cuda:0 .. cuda:{torch.cuda.device_count() - 1}")


def validate_config(cfg: DictConfig, check_hardware: bool = True) -> DictConfig:
    """Check every field's range and the cross-field rules; raise :class:`ConfigError`.

    Cross-field rules (the paper's hardware bounds and geometric sanity):
    ``T_LLM > t_edge``, ``T_HAPS > t_cloud``, T_LLM and T_HAPS whole numbers of control
    steps, altitudes inside the airspace, mission distances ordered, T_max at least one
    control step, d_safe below the lateral extent of the airspace, α with a positive sum
    (on the simplex when not normalized), a replay buffer at least one batch and one swarm
    step long. Every number must be finite. ``check_hardware``: ``train.device`` must exist
    on this machine (the CLI skips it when a sweep is sent to a cluster).
    """
    missing = sorted(OmegaConf.missing_keys(cfg)) if hasattr(OmegaConf, "missing_keys") else []
    if missing:
        raise ConfigError(missing[0], "???", "a value must be given (it is missing)")
    for key, value, meta, _ in _walk(RootConfig, cfg, ""):
        _check_value(key, value, meta)
    c, s, p = cfg.cognition, cfg.scenario, cfg.physics
    if int(c.memory_k) < 1:  # K = 0 would leave the edge prompt without its in-context examples
        raise ConfigError("cognition.memory_k", c.memory_k,
                          ">= 1 and <= 100 (K few-shot examples per edge prompt)")
    seeds = [int(v) for v in cfg.train.eval_seeds]
    if len(set(seeds)) != len(seeds):
        dup = sorted({v for v in seeds if seeds.count(v) > 1})
        raise ConfigError("train.eval_seeds", seeds,
                          f"distinct seeds (repeated: {dup}: the same flights twice)")
    haps_min = max(HAPS_MIN_ALTITUDE_M, float(s.airspace_size_m[2]))
    if float(cfg.radio.haps.altitude_m) < haps_min:
        raise ConfigError("radio.haps.altitude_m", cfg.radio.haps.altitude_m,
                          f">= {haps_min:g} m (a platform above the towers and the UAV corridor: at least "
                          f"{HAPS_MIN_ALTITUDE_M:g} m and the airspace height; the paper's HAPS flies at "
                          "20000 m)")
    if c.t_llm_s <= c.t_edge_s:
        raise ConfigError("cognition.t_llm_s", c.t_llm_s, f"> cognition.t_edge_s = {c.t_edge_s} (T_LLM > t_edge)")
    if c.t_haps_s <= c.t_cloud_s:
        raise ConfigError("cognition.t_haps_s", c.t_haps_s, f"> cognition.t_cloud_s = {c.t_cloud_s} (T_HAPS > t_cloud)")
    if c.t_llm_s < p.dt_s:
        raise ConfigError("cognition.t_llm_s", c.t_llm_s, f">= physics.dt_s = {p.dt_s}")
    for key in ("t_llm_s", "t_haps_s"):
        if not _whole_steps(float(c[key]), float(p.dt_s)):
            raise ConfigError(f"cognition.{key}", c[key],
                              f"a whole number of control steps of physics.dt_s = {p.dt_s} s")
    size = [float(v) for v in s.airspace_size_m]
    lateral = min(size[0], size[1])
    if s.d_safe_m >= lateral / 2:
        raise ConfigError("scenario.d_safe_m", s.d_safe_m,
                          f"< half the smaller lateral airspace size = {lateral / 2:g} m "
                          "(UAVs spawn and fly at least d_safe apart)")
    alpha = [float(v) for v in cfg.env.reward.alpha]
    if sum(alpha) <= 0.0:
        raise ConfigError("env.reward.alpha", alpha, "three weights >= 0 with a positive sum "
                                                      "(they are normalized onto the simplex)")
    if not bool(cfg.env.reward.normalize_alpha) and abs(sum(alpha) - 1.0) > 1e-6:
        raise ConfigError("env.reward.alpha", alpha, "weights summing to 1 when env.reward.normalize_alpha=false")
    lc = cfg.learner
    need = max(int(lc.batch_size), int(s.num_uavs))
    if int(lc.buffer_size) < need:
        raise ConfigError("learner.buffer_size", int(lc.buffer_size),
                          f">= max(learner.batch_size, scenario.num_uavs) = {need} (one batch, one swarm step)")
    for name in list(lc.get("motion_features", []) or []):
        if str(lc.name) != "ddqn" or str(lc.get("q_head", "flat")) != "factored":
            raise ConfigError("learner.motion_features", list(lc.motion_features),
                              "[] unless learner.name=ddqn and learner.q_head=factored (the motion branch of the factored head; "
                              "method=ddqn sets it: use method=envelope for Envelope, or learner.motion_features=[])")
        if not bool(cfg.env.observation.get(name, False)):
            raise ConfigError("learner.motion_features", list(lc.motion_features),
                              f"observation groups that are on; env.observation.{name} is false")
    for tier in ("edge", "haps"):
        llm = cfg.llm[tier]
        if llm.backend == "openai":
            retries = int(llm.max_retries)
            budget = float(llm.timeout_s) * (retries + 1) + float(llm.retry_backoff_s) * 2 ** retries
            if budget > 86400.0:
                raise ConfigError(f"llm.{tier}.timeout_s", llm.timeout_s,
                                  "a finite time whose retries (timeout_s x (max_retries + 1) + back-off) "
                                  "stay within one day")
    if check_hardware:
        check_device(cfg.train.device)
    height = s.airspace_size_m[2]
    if s.max_altitude_m > height:
        raise ConfigError("scenario.max_altitude_m", s.max_altitude_m, f"<= airspace height {height}")
    if s.min_altitude_m >= s.max_altitude_m:
        raise ConfigError("scenario.min_altitude_m", s.min_altitude_m, f"< scenario.max_altitude_m = {s.max_altitude_m}")
    if s.min_mission_distance_m > s.max_mission_distance_m:
        raise ConfigError(
            "scenario.min_mission_distance_m", s.min_mission_distance_m,
            f"<= scenario.max_mission_distance_m = {s.max_mission_distance_m}",
        )
    if s.t_max_s < p.dt_s:
        raise ConfigError("scenario.t_max_s", s.t_max_s, f">= physics.dt_s = {p.dt_s}")
    for tier in ("edge", "haps"):
        llm = cfg.llm[tier]
        if llm.backend == "replay" and not llm.get("transcript"):
            raise ConfigError(f"llm.{tier}.transcript", None, "the path of a recorded llm_transcript.jsonl (backend replay)")
    if cfg.learner.exploration_final_eps > cfg.learner.exploration_initial_eps:
        raise ConfigError(
            "learner.exploration_final_eps", cfg.learner.exploration_final_eps,
            f"<= learner.exploration_initial_eps = {cfg.learner.exploration_initial_eps}",
        )
    return cfg
