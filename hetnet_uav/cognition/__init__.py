"""The cognitive tiers (paper Sec. IV): edge-LLM reflection per UAV every T_LLM and the
HAPS meta-controller every T_HAPS, as a wrapper around the environment.

:func:`wrap_env` is the one entry point the runner calls.
"""

from __future__ import annotations


def wrap_env(env, cfg, run_dir=None):
    """``env`` unchanged when neither ``cfg.method.edge_llm`` nor ``cfg.method.haps_llm``;
    else a :class:`~hetnet_uav.cognition.wrapper.CognitiveSwarmEnv` around it that writes
    ``llm_transcript.jsonl`` into ``run_dir`` (in memory only when ``run_dir`` is None)."""
    method = cfg.method
    if not (bool(method.edge_llm) or bool(method.haps_llm)):
        return env
    from .wrapper import CognitiveSwarmEnv

    return CognitiveSwarmEnv(env, cfg, run_dir)


__all__ = ["wrap_env"]
