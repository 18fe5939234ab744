"""Range and cross-field validation of a composed config, with one-line errors."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterator

from omegaconf import DictConfig, ListConfig, OmegaConf

from .errors import UserError
from .fields import describe_range
from .root import RootConfig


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
        yield key, value, dict(f.metadata), ftype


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
    if not meta or value is None:
        return
    allowed = describe_range(meta)
    if "choices" in meta and value not in meta["choices"]:
        raise ConfigError(key, value, allowed)
    values = list(value) if isinstance(value, (list, tuple, ListConfig)) else [value]
    if "length" in meta and isinstance(value, (list, tuple, ListConfig)) and len(values) != meta["length"]:
        raise ConfigError(key, OmegaConf.to_object(value) if isinstance(value, ListConfig) else value, allowed)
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
            shown = OmegaConf.to_object(value) if isinstance(value, ListConfig) else value
            raise ConfigError(key, shown, allowed)


def validate_config(cfg: DictConfig) -> DictConfig:
    """Check every field's range and the cross-field rules; raise :class:`ConfigError`.

    Cross-field rules (the paper's hardware bounds and geometric sanity):
    ``T_LLM > t_edge``, ``T_HAPS > t_cloud``, altitudes inside the airspace,
    mission distances ordered, T_max at least one control step.
    """
    missing = sorted(OmegaConf.missing_keys(cfg)) if hasattr(OmegaConf, "missing_keys") else []
    if missing:
        raise ConfigError(missing[0], "???", "a value must be given (it is missing)")
    for key, value, meta, _ in _walk(RootConfig, cfg, ""):
        _check_value(key, value, meta)
    c, s, p = cfg.cognition, cfg.scenario, cfg.physics
    if c.t_llm_s <= c.t_edge_s:
        raise ConfigError("cognition.t_llm_s", c.t_llm_s, f"> cognition.t_edge_s = {c.t_edge_s} (T_LLM > t_edge)")
    if c.t_haps_s <= c.t_cloud_s:
        raise ConfigError("cognition.t_haps_s", c.t_haps_s, f"> cognition.t_cloud_s = {c.t_cloud_s} (T_HAPS > t_cloud)")
    if c.t_llm_s < p.dt_s:
        raise ConfigError("cognition.t_llm_s", c.t_llm_s, f">= physics.dt_s = {p.dt_s}")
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
