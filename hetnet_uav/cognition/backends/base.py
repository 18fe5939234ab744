"""The interface every LLM backend implements."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional


@dataclass(frozen=True)
class Request:
    """One LLM call: who asks, what, and when (simulated)."""

    tier: str  # "edge" or "haps"
    caller: int  # UAV slot id, or -1 for the HAPS
    prompt: str
    sim_time_s: float
    num_zones: int = 0  # HAPS: zones the answer must cover


@dataclass(frozen=True)
class Completion:
    """A backend's answer: ``text`` or an ``error`` (never both None)."""

    text: Optional[str]
    error: Optional[str] = None
    wall_latency_s: float = 0.0  # from submission to answer [s]
    attempts: int = 1
    recorded_latency_s: Optional[float] = None  # replay: the recorded wall latency [s]
    recorded_delay_steps: Optional[int] = None  # replay: recorded steps from request to effect


class LLMBackend:
    """A backend answers prompts. Synchronous backends (``is_async = False``) implement
    :meth:`complete` and are called inline; asynchronous ones implement :meth:`acomplete`
    and run on the scheduler's event loop, concurrently."""

    name = "base"
    is_async = False
    model = ""

    def complete(self, request: Request) -> Completion:  # pragma: no cover - interface
        raise NotImplementedError

    async def acomplete(self, request: Request) -> Completion:  # pragma: no cover - interface
        raise NotImplementedError

    async def aclose(self) -> None:
        return None

    def close(self) -> None:
        return None
