"""The two LLM tiers: edge reflection and HAPS meta-controller (owned by cognition)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Optional

from .fields import bounded


@dataclass
class LLMBackendConfig:
    """One LLM backend (edge or HAPS tier).

    ``rule`` is an offline, deterministic rule-based stand-in (not an LLM); ``openai`` any
    OpenAI-compatible chat-completions server; ``replay`` a recorded ``llm_transcript.jsonl``.
    """

    backend: str = bounded(choices=["rule", "openai", "replay"])
    model: str = ""
    base_url: str = "http://127.0.0.1:8000/v1"
    api_key_env: str = "OPENAI_API_KEY"  # env var holding the key; a dummy key when unset
    temperature: float = bounded(0.0, ge=0.0, le=2.0)
    max_tokens: int = bounded(64, ge=1)
    timeout_s: float = bounded(30.0, gt=0.0)  # deadline of each HTTP attempt, the whole answer read [s]
    max_answer_bytes: int = bounded(65536, ge=64)  # response body read at most; longer: a failed call
    max_retries: int = bounded(2, ge=0)  # on 429, 5xx, timeouts, connection errors
    retry_backoff_s: float = bounded(0.5, ge=0.0)  # first back-off; doubles per retry [s]
    max_concurrency: int = bounded(32, ge=1)  # requests in flight at once
    structured_output: bool = False  # response_format json_schema (vLLM, SGLang, OpenAI)
    system_prompt: Optional[str] = None  # optional system message before the prompt
    extra_body: Dict[str, Any] = field(default_factory=dict)  # e.g. chat_template_kwargs
    transcript: Optional[str] = None  # replay: path of a recorded llm_transcript.jsonl
    on_missing: str = bounded("error", choices=["error", "fallback"])  # replay miss
    rule_example_blend: float = bounded(0.5, ge=0.0, le=1.0)  # rule: weight of few-shot mean


@dataclass
class LLMConfig:
    """Backends of the two tiers."""

    edge: LLMBackendConfig = field(default_factory=LLMBackendConfig)
    haps: LLMBackendConfig = field(default_factory=LLMBackendConfig)


@dataclass
class CognitionConfig:
    """Timescales, latencies, trigger and memory of the cognitive tiers."""

    t_llm_s: float = bounded(gt=0.0)  # T_LLM, edge reflection interval
    t_haps_s: float = bounded(gt=0.0)  # T_HAPS, HAPS coordination interval
    t_edge_s: float = bounded(ge=0.0)  # t_edge, edge inference latency
    t_cloud_s: float = bounded(ge=0.0)  # t_cloud, HAPS inference + transmission latency
    rho_thresh: float = bounded()  # reflection trigger threshold on interval reward
    memory_k: int = bounded(ge=1, le=100)  # K few-shot examples (validate.py: 0 is refused)
    memory_size: int = bounded(ge=1)  # D^m capacity per UAV [experiences]
    trigger: str = bounded(choices=["threshold", "always"])
    latency_mode: str = bounded(choices=["modeled", "measured"])
    on_late: str = bounded(choices=["wait", "apply_late", "drop"])
    wr_stable_mbps: float = bounded()  # Stable link if WR >= this
    warning_factor: float = bounded(gt=1.0)  # Warning zone up to this x d_safe
    target_near_m: float = bounded(gt=0.0)
    target_far_m: float = bounded(gt=0.0)
    haps_near_quota_fraction: float = bounded(gt=0.0, le=1.0)
    haps_rule: str = bounded("near_quota", choices=["near_quota", "breach", "offload"])  # rule HAPS tier
    write_transcript: bool = True  # llm_transcript.jsonl in the run directory
    transcript_segment_mb: float = bounded(8.0, ge=0.0)  # rotate it into gzip segments at this size (0: never)
    wait_margin_s: float = bounded(5.0, ge=0.0)  # on_late=wait: extra wall time before giving up
    # circuit breaker of each network tier (docs/modeling/cognition.md)
    breaker_failures: int = bounded(5, ge=1)  # consecutive failed calls that make a tier degraded
    breaker_wait_budget_s: float = bounded(120.0, gt=0.0)  # wall time waited on failing calls since the last success
    breaker_retry_ticks: int = bounded(1, ge=1)  # degraded: tier ticks skipped before the first probe call
    breaker_max_retry_ticks: int = bounded(64, ge=1)  # back-off doubles per failed probe up to this
    max_failure_fraction: float = bounded(0.1, ge=0.0, le=1.0)  # above it (any tier), the run exits 4


@dataclass
class MethodConfig:
    """Which method is trained: learner plus which cognitive tiers are on."""

    name: str = bounded(choices=["ddqn", "envelope", "hier_llm", "edge_only", "haps_only",
                                 "random", "hover_best_node", "scripted"])
    edge_llm: bool = False
    haps_llm: bool = False
    reference: bool = False  # a reference policy (no learning): random, hover_best_node, scripted
    # reference association (hover_best_node, scripted): A3-style event on the estimated rate
    handover_hysteresis_mbps: float = bounded(5.0, ge=0.0)  # candidate must beat the serving node by this
    time_to_trigger_s: float = bounded(0.2, ge=0.0, le=10.0)  # ... for this long without interruption
    # scripted motion
    avoid_neighbours: bool = True  # separation rule on top of go-to-target (false: the naive controller)
    lookahead_s: float = bounded(0.5, gt=0.0, le=10.0)  # primitive scored by the target distance after this
    avoid_range_factor: float = bounded(8.0, gt=0.0)  # neighbours within this x d_safe are checked
    avoid_margin_factor: float = bounded(2.0, gt=0.0)  # predicted closest approach must stay above this x d_safe
    avoid_horizon_s: float = bounded(2.0, gt=0.0, le=10.0)  # closest approach predicted over this
