"""Timescales and latency of the LLM calls in simulated time (paper Sec. V-A).

Latency in control steps: an answer requested at step k (simulated time k·dt) takes effect
at step ``k + n`` with ``n = ceil(latency / dt)``. The quotient is computed with a tolerance
of 1e-9 steps because floating point makes exact multiples look fractional
(``2.55 / 0.05 = 50.99999999999999``, ``0.6 / 0.05 = 11.999999999999998``): ``n =
ceil(latency / dt - 1e-9)``. With Table I, t_edge = 0.6 s gives n = 12 and t_cloud = 2.55 s
gives n = 51 (2.55 s is exactly 51 steps; were it 2.53 s it would round *up* to 51 as well,
so that an answer never acts earlier than its latency allows).

"Takes effect at step k + n" means: once the environment has advanced n steps after the
request, the new weights / directive are set, so the transition that starts at step k + n
is the first one governed by them.

Latency modes:

- ``modeled``: n from the configured latency (t_edge, t_cloud). A real backend's answer
  that is not back at step k + n is handled by ``on_late``: ``wait`` blocks the simulation
  until it is (up to the backend's timeout budget + ``wait_margin_s``), ``apply_late``
  applies it at the first step it is found back, ``drop`` discards it (a counted failure).
- ``measured``: n from the measured wall-clock latency L of the call (replay: the recorded
  one). While a call is outstanding the simulation does not run ahead of the wall clock
  by more than the call's age (it waits just enough), so the answer lands exactly at
  ``k + ceil(L / dt)``.

All requests of a tick are submitted at once and run concurrently on one background event
loop (bounded by each backend's ``max_concurrency``); the simulation waits only when an
answer is due and not back. Synchronous backends (rule, replay) answer inline; in modeled
mode a tick's calls to them go out as one :class:`TicketBatch` (``backend.complete_batch``,
one object with columns instead of a :class:`Ticket` per call; their due steps do not
depend on wall time) and come back as :class:`BatchResolution`, in the same order and at
the same steps as one ticket per call would.

:class:`CircuitBreaker` (one per network tier): after ``breaker_failures`` consecutive
failed calls, or once ``breaker_wait_budget_s`` of wall time went into failing calls since
the last success, the tier is *degraded*: it sends nothing and uses its fallback, and the
simulation no longer waits for its outstanding calls. Both bounds are exact: once a call has
failed, a tick sends no more calls than the failures still needed to open the breaker (a
call that succeeds closes it again), and the simulation never waits on a call past the
wall budget that is left (:attr:`CallScheduler.wait_cap_s`; the call is then a ``timeout``).
The breaker's state outlives its wrapper (:meth:`CircuitBreaker.state_dict`): evaluation
starts where training left it. It then skips ``breaker_retry_ticks``
tier ticks, sends one probe call, and doubles the skip after each failed probe (up to
``breaker_max_retry_ticks``); a successful answer closes it again. The back-off counts the
tier's ticks in simulated time, so a run's calls do not depend on the machine's speed.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import dataclasses
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .backends.base import Completion, LLMBackend, Request, RequestBatch
from .backends.replay import ReplayMissError
from .kernels import stale_hits_kernel

STEP_TOLERANCE = 1e-9


def delay_steps(latency_s: float, dt_s: float) -> int:
    """Control steps until an answer with this latency takes effect: ceil(latency/dt − 1e-9)."""
    if dt_s <= 0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    if latency_s < 0 or not math.isfinite(latency_s):
        raise ValueError(f"latency_s must be finite and >= 0, got {latency_s}")
    return max(0, math.ceil(latency_s / dt_s - STEP_TOLERANCE))


def interval_steps(interval_s: float, dt_s: float) -> int:
    """Control steps per reflection interval (T_LLM / dt, T_HAPS / dt), rounded to nearest."""
    n = int(round(interval_s / dt_s))
    if n < 1 or abs(n * dt_s - interval_s) > 1e-6 * max(1.0, interval_s):
        raise ValueError(f"interval {interval_s} s is not a whole number of control steps of {dt_s} s")
    return n


class CircuitBreaker:
    """Consecutive-failure and wall-budget breaker of one tier (module doc).

    :meth:`allowance` is asked once per tier tick how many of its requests may go out;
    :meth:`record` is told the outcome of each batch of resolved calls.
    """

    def __init__(self, tier: str, failures: int = 5, wait_budget_s: float = 120.0, retry_ticks: int = 1,
                 max_retry_ticks: int = 64, enabled: bool = True, logger=None):
        self.tier, self.enabled = tier, bool(enabled)
        self.failures, self.wait_budget_s = int(failures), float(wait_budget_s)
        self.retry_ticks, self.max_retry_ticks = int(retry_ticks), int(max(max_retry_ticks, retry_ticks))
        self.state = "closed"  # closed | open | probing
        self.consecutive = 0
        self.failed_wall_s = 0.0  # wall time of failing calls since the last success
        self.backoff = self.retry_ticks
        self.skip_left = 0
        self.opened = 0  # times the tier became degraded
        self.recovered = 0
        self.skipped = 0  # requests not sent because the tier was degraded
        self._log = logger

    @property
    def degraded(self) -> bool:
        return self.state != "closed"

    def allowance(self, n: int) -> int:
        """How many of this tick's ``n`` requests to send (the rest use the fallback)."""
        if n <= 0:
            return 0
        if not self.enabled:
            return n
        if self.state == "closed":  # failing already: no more calls than the failures still to go
            return n if self.consecutive == 0 else min(n, self.failures - self.consecutive)
        if self.state == "open" and self.skip_left > 0:
            self.skip_left -= 1
            self.skipped += n
            return 0
        if self.state == "open":  # back-off over: one probe call
            self.state = "probing"
            self.skipped += n - 1
            return 1
        self.skipped += n  # probing: the probe is still out
        return 0

    def record(self, successes: int, failures: int, failed_wall_s: float = 0.0, reason: str = "") -> None:
        """Outcome of a batch of resolved calls (``failed_wall_s``: the longest failed call's wall time)."""
        if not self.enabled or (successes == 0 and failures == 0):
            return
        if successes:
            if self.state != "closed":
                self.recovered += 1
                if self._log is not None and self.recovered == 1:
                    self._log.warning("llm.%s: recovered, an answer came back; calling again (degraded %d time(s) "
                                      "so far)", self.tier, self.opened)
            self.state, self.consecutive, self.failed_wall_s, self.backoff = "closed", 0, 0.0, self.retry_ticks
            return
        self.consecutive += failures
        self.failed_wall_s += max(0.0, float(failed_wall_s))
        if self.state == "probing":  # the probe failed: wait longer
            self.backoff = min(2 * self.backoff, self.max_retry_ticks)
            self.state, self.skip_left = "open", self.backoff
            return
        if self.state == "closed" and (self.consecutive >= self.failures or self.failed_wall_s >= self.wait_budget_s):
            why = (f"{self.consecutive} consecutive failed calls" if self.consecutive >= self.failures
                   else f"{self.failed_wall_s:.1f} s of wall time spent on failing calls")
            self.state, self.skip_left, self.backoff = "open", self.retry_ticks, self.retry_ticks
            self.opened += 1
            if self._log is not None and self.opened == 1:
                self._log.warning(
                    "llm.%s: degraded after %s (last: %s); it stops calling and uses its fallback, probing "
                    "again after %d, then up to %d ticks (counted in the run summary; cognition.breaker_*)",
                    self.tier, why, reason or "failure", self.retry_ticks, self.max_retry_ticks)

    def remaining_budget_s(self) -> float:
        """Wall time [s] failing calls may still take before the breaker opens (inf: disabled)."""
        if not self.enabled:
            return math.inf
        return max(0.0, self.wait_budget_s - self.failed_wall_s)

    #: what :meth:`state_dict` hands over (the counters of opened / recovered / skipped stay)
    STATE = ("state", "consecutive", "failed_wall_s", "backoff", "skip_left")

    def state_dict(self) -> dict:
        """The breaker's state, for a new wrapper of the same run (training -> evaluation)."""
        return {k: getattr(self, k) for k in self.STATE}

    def load_state_dict(self, state: dict) -> None:
        """Continue from :meth:`state_dict`; a probe still out is gone with its wrapper (the next
        tick sends a new one)."""
        for k in self.STATE:
            setattr(self, k, state[k])
        if self.state == "probing":
            self.state, self.skip_left = "open", 0

    def record_resolved(self, successes: int, fails: list) -> None:
        """:meth:`record` of resolved calls: ``successes`` and the failed ``(Resolution, outcome)``
        pairs (their longest wall time since submission, the last one's error as the reason)."""
        if not self.enabled or (successes == 0 and not fails):
            return
        now = time.perf_counter()
        wall = max((now - r.ticket.submit_wall_s for r, _ in fails), default=0.0)
        reason = ""
        if fails:
            r, o = fails[-1]
            reason = (r.completion.error if r.completion is not None and r.completion.error else None) or o
        self.record(successes, len(fails), wall, reason)

    def stats(self) -> dict:
        return {"degraded": self.opened, "recovered": self.recovered, "skipped": self.skipped,
                "state": self.state}


class BackgroundLoop:
    """An asyncio event loop on a daemon thread, for the asynchronous backends."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name="hetnet-llm-loop", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.loop.run_forever()

    def submit(self, coro) -> concurrent.futures.Future:
        return asyncio.run_coroutine_threadsafe(coro, self.loop)

    def close(self, backends=()) -> None:
        if not self.loop.is_running():
            return
        for b in backends:
            try:
                self.submit(b.aclose()).result(timeout=5.0)
            except Exception:  # noqa: BLE001 - shutting down
                pass
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(timeout=5.0)
        if not self._thread.is_alive():
            self.loop.close()


@dataclass
class Ticket:
    """One outstanding call."""

    request: Request
    request_step: int
    submit_wall_s: float
    future: Optional[concurrent.futures.Future] = None
    completion: Optional[Completion] = None
    due_step: Optional[int] = None
    stale: bool = False
    late: bool = False
    extra: dict = field(default_factory=dict)

    def done(self) -> bool:
        return self.completion is not None or (self.future is not None and self.future.done())

    def get(self, timeout: Optional[float] = 0.0) -> Optional[Completion]:
        """The completion, waiting up to ``timeout`` s (None: forever); None if not back."""
        if self.completion is None and self.future is not None:
            try:
                self.completion = self.future.result(timeout=timeout)
            except concurrent.futures.TimeoutError:
                return None
            except concurrent.futures.CancelledError:
                self.completion = Completion(None, "cancelled", time.perf_counter() - self.submit_wall_s)
            except Exception as exc:  # noqa: BLE001 - a backend bug must not crash the run
                self.completion = Completion(
                    None, f"{type(exc).__name__}: {exc}", time.perf_counter() - self.submit_wall_s
                )
        return self.completion


@dataclass
class Resolution:
    """A call whose fate is decided at ``step``: ``status`` is ``apply`` (completion to
    parse and apply), ``late_dropped``, ``timeout``, ``discarded`` or ``unresolved``."""

    ticket: Ticket
    completion: Optional[Completion]
    status: str
    step: int


def with_wall_latency(c: Completion, wall_latency_s: float) -> Completion:
    """``dataclasses.replace(c, wall_latency_s=...)`` without its field introspection (10x dearer)."""
    return Completion(c.text, c.error, wall_latency_s, c.attempts, c.recorded_latency_s, c.recorded_delay_steps)


def _as_batch(requests) -> RequestBatch:
    """A list of requests of one tier and one simulated time as a :class:`RequestBatch`."""
    requests = list(requests)
    if not requests:
        return RequestBatch("edge", [], [], 0.0)
    r0 = requests[0]
    if any((r.tier, r.sim_time_s, r.num_zones) != (r0.tier, r0.sim_time_s, r0.num_zones) for r in requests):
        raise ValueError("a batch holds requests of one tier at one simulated time")
    return RequestBatch(r0.tier, [r.caller for r in requests], [r.prompt for r in requests], r0.sim_time_s,
                        r0.num_zones)


@dataclass
class TicketBatch:
    """The calls of one tick to a synchronous backend, answered inline at submission.

    Columns over the R calls, in submission order. Every answer came back when the batch
    call returned, so each call's wall latency is the batch's ``wall_latency_s`` [s].
    """

    requests: RequestBatch  # (R,)
    callers: np.ndarray  # (R,) int64
    request_step: int
    submit_wall_s: float
    wall_latency_s: float
    completions: list  # (R,) Completion; their own wall_latency_s is not used
    due: np.ndarray  # (R,) int64, the step each answer takes effect
    open: np.ndarray  # (R,) bool, fate not decided yet
    stale: np.ndarray  # (R,) bool, the caller's flight ended (discard)
    callers_sorted: bool = False  # callers strictly ascending (discard by binary search)
    # (k,) positions marked stale since the last resolution (ascending arrays; the discard-only
    # steps resolve them without a pass over the batch's columns)
    stale_new: list = field(default_factory=list)
    n_open: int = -1  # open calls (-1: all R, set in __post_init__)
    due_min: int = 0  # the smallest due step at submission (a lower bound for the open calls)

    def __post_init__(self):
        if self.n_open < 0:
            self.n_open = int(np.count_nonzero(self.open))
        if self.due.size:
            self.due_min = int(self.due.min())

    def ticket(self, i: int) -> Ticket:
        """Call ``i`` as a :class:`Ticket` (the per-call paths: discarded, drained)."""
        c = with_wall_latency(self.completions[i], self.wall_latency_s)
        return Ticket(self.requests[i], self.request_step, self.submit_wall_s, completion=c,
                      due_step=int(self.due[i]), stale=bool(self.stale[i]))


@dataclass
class BatchResolution:
    """Calls ``pos`` (k,) of ``batch`` (submission order) decided at ``step``: those with
    ``discarded[j]`` are ``discarded`` (stale), the others ``apply``."""

    batch: TicketBatch
    pos: np.ndarray
    discarded: np.ndarray
    step: int


class CallScheduler:
    """Submits one tier's calls and decides, step by step, which answers take effect.

    :param backend: the tier's backend
    :param latency_s: modeled latency (t_edge or t_cloud) [s]
    :param dt_s: control period T_fast [s]
    :param mode: ``modeled`` or ``measured``
    :param on_late: ``wait``, ``apply_late`` or ``drop`` (modeled mode)
    :param loop: event loop for asynchronous backends (required if the backend is async)
    :param wait_timeout_s: longest wall time to wait for one answer before a ``timeout``
    """

    def __init__(
        self,
        backend: LLMBackend,
        latency_s: float,
        dt_s: float,
        mode: str = "modeled",
        on_late: str = "wait",
        loop: Optional[BackgroundLoop] = None,
        wait_timeout_s: float = 60.0,
    ):
        if mode not in ("modeled", "measured"):
            raise ValueError(f"latency_mode must be 'modeled' or 'measured', got {mode!r}")
        if on_late not in ("wait", "apply_late", "drop"):
            raise ValueError(f"on_late must be 'wait', 'apply_late' or 'drop', got {on_late!r}")
        if backend.is_async and loop is None:
            raise ValueError("an asynchronous backend needs a BackgroundLoop")
        self.backend, self.dt_s, self.mode, self.on_late, self.loop = (
            backend,
            float(dt_s),
            mode,
            on_late,
            loop,
        )
        self.latency_steps = delay_steps(latency_s, dt_s)
        self.wait_timeout_s = float(wait_timeout_s)
        self.pending: list[Ticket] = []
        self._busy: set[int] = set()
        self._next_due = math.inf  # modeled mode: earliest due step of a pending call
        self._flagged = False  # some pending call is stale or late (resolve must look at it)
        # synchronous backend, modeled latency: a tick's calls go out as one TicketBatch
        self.batchable = not backend.is_async and mode == "modeled"
        self.batches: list[TicketBatch] = []
        self._batch_next_due = math.inf  # earliest due step of an open call of a batch
        self._batch_flagged = False  # some open call of a batch is stale
        self.wait_wall_s = 0.0  # wall time the simulation spent waiting for answers
        self.fast_fail = False  # degraded tier: never block on an answer that is not back
        self.wait_cap_s = math.inf  # no call is waited on past this age [s] (the breaker's budget left)

    def busy(self, caller: int) -> bool:
        return caller in self._busy or any(bool((b.open & (b.callers == caller)).any()) for b in self.batches)

    def busy_mask(self, num_callers: int) -> np.ndarray:
        mask = np.zeros(num_callers, dtype=bool)
        if self._busy:
            ids = np.fromiter((c for c in self._busy if 0 <= c < num_callers), dtype=np.int64)
            mask[ids] = True
        for b in self.batches:
            ids = b.callers[b.open]
            mask[ids[(ids >= 0) & (ids < num_callers)]] = True
        return mask

    def _complete_one(self, req: Request) -> Completion:
        """A synchronous backend's answer to one request; an exception becomes a failed completion."""
        try:
            return self.backend.complete(req)
        except ReplayMissError:
            raise
        except Exception as exc:  # noqa: BLE001 - never crash the run
            return Completion(None, f"{type(exc).__name__}: {exc}")

    def submit_batch(self, requests: RequestBatch, step: int) -> TicketBatch:
        """Send all requests of this tick to the synchronous backend in one call (``batchable``).

        ``backend.complete_batch`` answers them; if it raises, each request is asked alone
        (:meth:`_complete_one`), so that a failing request fails by itself as with :meth:`submit`.
        """
        if not self.batchable:
            raise RuntimeError("submit_batch needs a synchronous backend and latency_mode=modeled")
        if not isinstance(requests, RequestBatch):
            requests = _as_batch(requests)
        t0 = time.perf_counter()
        try:
            comps = list(self.backend.complete_batch(requests))
            if len(comps) != len(requests):
                raise ValueError(f"complete_batch returned {len(comps)} answers for {len(requests)} requests")
        except ReplayMissError:
            raise
        except Exception:  # noqa: BLE001 - retried call by call
            comps = [self._complete_one(r) for r in requests]
        wall = time.perf_counter() - t0
        n, step = len(requests), int(step)
        due = np.full(n, step + self.latency_steps, dtype=np.int64)
        if getattr(self.backend, "recorded_delays", True):
            for i, c in enumerate(comps):
                if c.recorded_delay_steps is not None:  # replay: as recorded
                    due[i] = step + int(c.recorded_delay_steps)
        callers = np.asarray(requests.callers, dtype=np.int64).reshape(n)
        b = TicketBatch(
            requests, callers, step, t0, wall, comps, due, np.ones(n, dtype=bool), np.zeros(n, dtype=bool),
            bool((callers[1:] > callers[:-1]).all()),
        )
        if n:
            self.batches.append(b)
            self._batch_next_due = min(self._batch_next_due, int(due.min()))
        return b

    def submit(self, requests: list[Request], step: int) -> list[Ticket]:
        """Send all requests of this tick at once; returns their tickets."""
        tickets = []
        for req in requests:
            t = Ticket(req, int(step), time.perf_counter())
            if self.backend.is_async:
                t.future = self.loop.submit(self.backend.acomplete(req))
            else:
                c = self._complete_one(req)
                t.completion = dataclasses.replace(c, wall_latency_s=time.perf_counter() - t.submit_wall_s)
            if t.completion is not None and t.completion.recorded_delay_steps is not None:
                t.due_step = t.request_step + int(t.completion.recorded_delay_steps)  # replay: as recorded
                self._next_due = min(self._next_due, t.due_step)
            elif self.mode == "modeled":
                t.due_step = t.request_step + self.latency_steps
                self._next_due = min(self._next_due, t.due_step)
            elif t.completion is not None:
                t.due_step = t.request_step + self._measured_steps(t.completion)
            self.pending.append(t)
            self._busy.add(req.caller)
            tickets.append(t)
        return tickets

    def _measured_steps(self, c: Completion) -> int:
        lat = c.recorded_latency_s if c.recorded_latency_s is not None else c.wall_latency_s
        return delay_steps(max(0.0, float(lat)), self.dt_s)

    def discard(self, callers) -> None:
        """Mark the outstanding calls of these callers stale (their UAV's flight ended)."""
        ids = np.unique(np.asarray(callers, dtype=np.int64).reshape(-1))  # ascending
        if not ids.size:
            return
        if self.pending:
            gone = set(ids.tolist())
            for t in self.pending:
                if t.request.caller in gone:
                    t.stale = True
                    self._flagged = True
        for b in self.batches:
            if b.callers_sorted and stale_hits_kernel is not None:  # one compiled binary search (below)
                out = np.empty(ids.size, dtype=np.int64)
                hit = out[:stale_hits_kernel(b.callers, b.open, b.stale, ids, out)]
            elif b.callers_sorted:  # the edge ticks' callers ascend (np.flatnonzero): binary search
                hit = np.minimum(np.searchsorted(b.callers, ids), b.callers.size - 1)
                hit = hit[(b.callers[hit] == ids) & b.open[hit] & ~b.stale[hit]]  # ascending
            else:
                # a few flights end per step: one comparison each
                mask = np.zeros(b.callers.shape, dtype=bool)
                for c in ids.tolist():
                    mask |= b.callers == c
                hit = np.flatnonzero(mask & b.open & ~b.stale)
            if hit.size:
                b.stale[hit] = True  # (the kernel marked them already)
                b.stale_new.append(hit)
                self._batch_flagged = True

    def has_work(self, step: int) -> bool:
        """Whether :meth:`resolve` or :meth:`resolve_batches` at ``step`` may decide anything
        (O(1); False on most steps)."""
        return self._tickets_have_work(step) or self._batches_have_work(step)

    def _tickets_have_work(self, step: int) -> bool:
        if not self.pending:
            return False
        return not (self.mode == "modeled" and step < self._next_due and not self._flagged)

    def stale_batches_only(self, step: int) -> bool:
        """At ``step`` the only work is discarding batched calls of ended flights (none due,
        no per-call ticket to decide)."""
        return (self._batch_flagged and bool(self.batches) and step < self._batch_next_due
                and not self._tickets_have_work(step))

    def _batches_have_work(self, step: int) -> bool:
        return bool(self.batches) and (step >= self._batch_next_due or self._batch_flagged)

    def resolve_batches(self, step: int) -> list[BatchResolution]:
        """Calls of :meth:`submit_batch` whose fate is decided at ``step``: stale ones are
        discarded at the first step after their flight ended, the others apply at their due step."""
        if not self._batches_have_work(step):
            return []
        if step < self._batch_next_due:  # nothing due: only the calls marked stale since the last time
            return self._resolve_stale(step)
        out, keep = [], []
        for b in self.batches:
            ready = b.open & (b.stale | (b.due <= step))
            b.stale_new = []
            if ready.any():
                pos = np.flatnonzero(ready)
                out.append(BatchResolution(b, pos, b.stale[pos], step))
                b.open[pos] = False
                b.n_open -= int(pos.size)
            if b.n_open:
                keep.append(b)
        self.batches = keep
        self._batch_flagged = False  # every open stale call was ready: none is left
        self._batch_next_due = min((int(b.due[b.open].min()) for b in keep), default=math.inf)
        return out

    def _resolve_stale(self, step: int) -> list[BatchResolution]:
        """:meth:`resolve_batches` at a step where no call is due: the positions :meth:`discard`
        listed, discarded, without a pass over the batches' columns."""
        out = []
        for b in self.batches:
            if not b.stale_new:
                continue
            new = b.stale_new
            pos = new[0] if len(new) == 1 else np.unique(np.concatenate(new))
            b.stale_new = []
            out.append(BatchResolution(b, pos, np.ones(pos.size, dtype=bool), step))
            b.open[pos] = False
            b.n_open -= int(pos.size)
        if any(b.n_open == 0 for b in self.batches):
            self.batches = [b for b in self.batches if b.n_open]
            # a lower bound (the due steps of closed calls may count): a step it names early does a full pass
            self._batch_next_due = min((b.due_min for b in self.batches), default=math.inf)
        self._batch_flagged = False
        return out

    def resolve(self, step: int) -> list[Resolution]:
        """Calls (of :meth:`submit`) whose fate is decided now that the environment is at ``step``."""
        if not self._tickets_have_work(step):
            return []
        out: list[Resolution] = []
        keep: list[Ticket] = []
        for t in self.pending:
            r = self._resolve_one(t, step)
            if r is None:
                keep.append(t)
            else:
                out.append(r)
                self._busy.discard(t.request.caller)
        self.pending = keep
        self._flagged = any(t.stale or t.late for t in keep)
        self._next_due = min(
            (t.due_step for t in keep if t.due_step is not None and not t.late), default=math.inf
        )
        return out

    def _resolve_one(self, t: Ticket, step: int) -> Optional[Resolution]:
        if t.stale:
            if t.future is not None and not t.future.done():
                t.future.cancel()
            return Resolution(t, t.get(0.0) if t.done() else None, "discarded", step)
        if self.mode == "modeled" or (
            t.completion is not None and t.completion.recorded_delay_steps is not None
        ):
            if t.late:  # apply_late: apply as soon as it is back
                c = t.get(0.0)
                return Resolution(t, c, "apply", step) if c is not None else self._check_timeout(t, step)
            if step < t.due_step:
                return None
            c = t.get(0.0)
            if c is not None:
                return Resolution(t, c, "apply", step)
            if self.on_late == "drop":
                t.future.cancel()
                return Resolution(t, None, "late_dropped", step)
            if self.on_late == "apply_late" and not self.fast_fail:
                t.late = True
                return None
            return self._wait(t, step, 0.0 if self.fast_fail else min(self.wait_timeout_s, self.wait_cap_s))
        # measured
        if t.done():
            c = t.get(0.0)
            if t.due_step is None:
                t.due_step = t.request_step + self._measured_steps(c)
            return Resolution(t, c, "apply", step) if step >= t.due_step else None
        sim_age = (step - t.request_step) * self.dt_s
        wall_age = time.perf_counter() - t.submit_wall_s
        if wall_age > min(self.wait_timeout_s, self.wait_cap_s) or self.fast_fail:
            t.future.cancel()
            return Resolution(t, None, "timeout", step)
        if sim_age > wall_age:  # the simulation would outrun the call: wait the difference
            t0 = time.perf_counter()
            c = t.get(min(sim_age - wall_age, max(0.0, self.wait_cap_s - wall_age)))
            self.wait_wall_s += time.perf_counter() - t0
            if c is not None:
                t.due_step = t.request_step + self._measured_steps(c)
                return Resolution(t, c, "apply", step) if step >= t.due_step else None
        return None

    def _wait(self, t: Ticket, step: int, budget_s: float) -> Resolution:
        t0 = time.perf_counter()
        remaining = max(0.0, budget_s - (t0 - t.submit_wall_s)) if budget_s > 0 else 0.0  # its age counts
        c = t.get(remaining)
        self.wait_wall_s += time.perf_counter() - t0
        if c is None:
            t.future.cancel()
            return Resolution(t, None, "timeout", step)
        return Resolution(t, c, "apply", step)

    def _check_timeout(self, t: Ticket, step: int) -> Optional[Resolution]:
        if time.perf_counter() - t.submit_wall_s > min(self.wait_timeout_s, self.wait_cap_s):
            t.future.cancel()
            return Resolution(t, None, "timeout", step)
        return None

    def drain(self, step: int) -> list[Resolution]:
        """At shutdown: everything still outstanding, as ``unresolved``."""
        out = []
        for t in self.pending:
            if t.future is not None and not t.future.done():
                t.future.cancel()
            out.append(Resolution(t, t.get(0.0) if t.done() else None, "unresolved", step))
        for b in self.batches:
            for i in np.flatnonzero(b.open).tolist():
                t = b.ticket(i)
                out.append(Resolution(t, t.completion, "unresolved", step))
        self.pending, self._busy, self._next_due, self._flagged = [], set(), math.inf, False
        self.batches, self._batch_next_due, self._batch_flagged = [], math.inf, False
        return out
