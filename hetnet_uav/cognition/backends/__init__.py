"""LLM backends of the cognitive tiers: ``rule`` (offline stand-in, not an LLM),
``openai`` (any OpenAI-compatible server), ``replay`` (a recorded transcript)."""

from __future__ import annotations

from .base import Completion, LLMBackend, Request, RequestBatch
from .openai_backend import OpenAIBackend
from .replay import ReplayBackend, ReplayMissError
from .rule import RuleEdgeBackend, RuleHapsBackend


def make_backend(backend_cfg, tier: str, cognition_cfg=None) -> LLMBackend:
    """The backend of one tier from ``llm.edge`` / ``llm.haps``.

    :param tier: ``"edge"`` or ``"haps"``
    """
    if tier not in ("edge", "haps"):
        raise ValueError(f"tier must be 'edge' or 'haps', got {tier!r}")
    kind = backend_cfg.backend
    if kind == "rule":
        # named as what it is, whatever llm.<tier>.model says (e.g. llm=openai llm.haps.backend=rule)
        if tier == "edge":
            return RuleEdgeBackend(float(backend_cfg.get("rule_example_blend", 0.5)), "rule-edge")
        frac = float(cognition_cfg.haps_near_quota_fraction) if cognition_cfg is not None else 0.8
        rule = "near_quota" if cognition_cfg is None else str(cognition_cfg.get("haps_rule", "near_quota"))
        return RuleHapsBackend(frac, "rule-haps", rule)
    if kind == "openai":
        return OpenAIBackend.from_config(backend_cfg)
    if kind == "replay":
        from hetnet_uav.config import ConfigError

        path = backend_cfg.get("transcript")
        if not path:
            raise ConfigError(
                f"llm.{tier}.transcript",
                path,
                "the path of a recorded llm_transcript.jsonl "
                "(backend=replay), e.g. llm.edge.transcript=outputs/<run>/llm_transcript.jsonl",
            )
        from pathlib import Path

        if not Path(path).is_file():
            raise ConfigError(f"llm.{tier}.transcript", str(path), "an existing llm_transcript.jsonl file")
        return ReplayBackend(path, tier, backend_cfg.get("on_missing", "error"))
    raise ValueError(f"llm.{tier}.backend={kind!r} is not allowed; allowed: 'rule', 'openai', 'replay'")


__all__ = [
    "Completion",
    "LLMBackend",
    "Request",
    "RequestBatch",
    "OpenAIBackend",
    "ReplayBackend",
    "ReplayMissError",
    "RuleEdgeBackend",
    "RuleHapsBackend",
    "make_backend",
]
