"""The interface every LLM backend implements."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence


@dataclass(frozen=True)
class Request:
    """One LLM call: who asks, what, and when (simulated)."""

    tier: str  # "edge" or "haps"
    caller: int  # UAV slot id, or -1 for the HAPS
    prompt: str
    sim_time_s: float
    num_zones: int = 0  # HAPS: zones the answer must cover


class PrefixedTexts(Sequence):
    """Texts that all start with one ``prefix``: item ``i`` is ``prefix + bodies[i]``, built when
    read (a tick's edge prompts share their role line; who reads the bodies skips building them)."""

    __slots__ = ("prefix", "bodies")

    def __init__(self, prefix: str, bodies: Sequence[str]):
        self.prefix, self.bodies = prefix, bodies

    def __len__(self) -> int:
        return len(self.bodies)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return PrefixedTexts(self.prefix, self.bodies[i])
        return self.prefix + self.bodies[i]

    def __eq__(self, other) -> bool:
        return isinstance(other, Sequence) and not isinstance(other, str) and list(self) == list(other)

    __hash__ = None


class RequestBatch(Sequence):
    """The requests of one tick as columns (``callers``, ``prompts``; one ``sim_time_s``):
    a sequence of :class:`Request` whose items are built on access, so that a batch of R
    calls holds no R request objects (they would outlive the young GC generations)."""

    __slots__ = ("tier", "callers", "prompts", "sim_time_s", "num_zones", "bodies")

    def __init__(self, tier: str, callers: Sequence[int], prompts: Sequence[str], sim_time_s: float,
                 num_zones: int = 0, bodies: Optional[Sequence[str]] = None):
        """``prompts``: a list, or :class:`PrefixedTexts` (kept as is: built when read).
        ``bodies``: optional, each prompt after its role line when the builder vouches that
        all are plain text (:attr:`..edge_agent.EdgeTick.bodies`; the transcript writes them
        without escaping)."""
        if len(callers) != len(prompts):
            raise ValueError(f"{len(callers)} callers but {len(prompts)} prompts")
        if bodies is not None and len(bodies) != len(prompts):
            raise ValueError(f"{len(bodies)} bodies but {len(prompts)} prompts")
        self.tier, self.callers = tier, list(callers)
        self.prompts = prompts if isinstance(prompts, PrefixedTexts) else list(prompts)
        self.sim_time_s, self.num_zones = float(sim_time_s), int(num_zones)
        self.bodies = None if bodies is None else list(bodies)

    def __len__(self) -> int:
        return len(self.prompts)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return Request(self.tier, self.callers[i], self.prompts[i], self.sim_time_s, self.num_zones)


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
    # completions may carry a recorded delay (replay); False lets the scheduler skip the check
    recorded_delays = True

    def complete(self, request: Request) -> Completion:  # pragma: no cover - interface
        raise NotImplementedError

    def complete_batch(self, requests: Sequence[Request]) -> list[Completion]:
        """Answers to all requests of one tick, in order (synchronous backends); ``requests``
        is often a :class:`RequestBatch`.

        The default calls :meth:`complete` once per request; a backend may answer faster in
        bulk but must give the same answers. An exception fails the whole batch (the
        scheduler then asks :meth:`complete` call by call, so that one bad request fails alone).
        """
        return [self.complete(r) for r in requests]

    async def acomplete(self, request: Request) -> Completion:  # pragma: no cover - interface
        raise NotImplementedError

    async def aclose(self) -> None:
        return None

    def close(self) -> None:
        return None
