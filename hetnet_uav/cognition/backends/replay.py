"""Answers from a recorded ``llm_transcript.jsonl``, keyed by the SHA-256 of the prompt.

A run made with a real LLM re-runs exactly without one: for a prompt, the recorded call of
the same caller at the same simulated time is used when there is one, else the next unused
recording of that prompt (in file order), else the last one. Recorded failures replay as
failures; the recorded wall latency comes back as ``recorded_latency_s`` so that
``latency_mode=measured`` replays exactly as well.

A prompt that was never recorded raises :class:`ReplayMissError` (``on_missing=error``) or
comes back as a failure (``on_missing=fallback``: the caller keeps its last valid weights /
the HAPS stays Idle, and the failure is counted).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from ..transcript import prompt_hash, read_transcript
from .base import Completion, LLMBackend, Request


class ReplayMissError(RuntimeError):
    """A prompt that the replayed transcript does not contain."""


class ReplayBackend(LLMBackend):
    """Replay of recorded answers for one tier (``edge`` or ``haps``)."""

    name = "replay"

    def __init__(self, transcript: str | Path, tier: str, on_missing: str = "error"):
        if on_missing not in ("error", "fallback"):
            raise ValueError(f"on_missing must be 'error' or 'fallback', got {on_missing!r}")
        path = Path(transcript)
        if not path.is_file():
            raise FileNotFoundError(f"llm.{tier}.transcript: no transcript file at {path}")
        self.path, self.tier, self.on_missing, self.model = path, tier, on_missing, f"replay:{path.name}"
        self._by_hash: dict[str, list[dict]] = defaultdict(list)
        for rec in read_transcript(path):
            if rec.get("tier") == tier and "prompt_sha256" in rec:
                self._by_hash[rec["prompt_sha256"]].append(rec)
        self._used: dict[str, set[int]] = defaultdict(set)

    def __len__(self) -> int:
        return sum(len(v) for v in self._by_hash.values())

    def _pick(self, h: str, request: Request) -> dict | None:
        recs = self._by_hash.get(h)
        if not recs:
            return None
        used = self._used[h]
        for i, rec in enumerate(recs):  # same caller, same simulated time
            if (
                i not in used
                and rec.get("caller") == request.caller
                and abs(float(rec.get("sim_time_s", -1e9)) - request.sim_time_s) < 1e-6
            ):
                used.add(i)
                return rec
        for i, rec in enumerate(recs):
            if i not in used:
                used.add(i)
                return rec
        return recs[-1]

    def complete(self, request: Request) -> Completion:
        h = prompt_hash(request.prompt)
        rec = self._pick(h, request)
        if rec is None:
            if self.on_missing == "error":
                raise ReplayMissError(
                    f"replay: {self.tier} prompt (sha256 {h[:12]}…, caller {request.caller}, "
                    f"t={request.sim_time_s:.2f} s) is not in {self.path}; set "
                    f"llm.{self.tier}.on_missing=fallback to keep the last valid answer"
                )
            return Completion(None, "replay_missing", 0.0)
        delay = None  # steps from request to effect, as recorded (None: the configured latency)
        text, error, outcome = rec.get("answer"), rec.get("error"), rec.get("outcome")
        if rec.get("request_step") is not None:
            if rec.get("applied_step") is not None:
                delay = int(rec["applied_step"]) - int(rec["request_step"])
            elif outcome in ("late_dropped", "timeout") and rec.get("resolved_step") is not None:
                delay = int(rec["resolved_step"]) - int(rec["request_step"])
        if outcome in ("late_dropped", "timeout"):  # the answer never took effect
            text, error = None, outcome
        return Completion(
            text, error, 0.0, recorded_latency_s=rec.get("wall_latency_s"), recorded_delay_steps=delay
        )
