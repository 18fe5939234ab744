"""``CognitiveSwarmEnv``: the two LLM tiers around a ``SwarmEnv`` (same array API).

Per control step (T_fast): the wrapped env steps; interval sums (scalarized reward, α,
crash) advance; at T_LLM ticks the edge agents of the triggered UAVs are prompted and at
T_HAPS ticks the HAPS controller — all prompts of a tick go out at once; answers whose time
has come (see :mod:`.scheduler`) are parsed and applied with ``env.set_parsed_weights`` /
``env.apply_haps_directive``. Applied after the step that reaches step k + n, so the
transition starting at k + n is the first one they govern (``info["alpha"]`` of the env
shows it). The env built the observation returned at step k + n before the answer was
applied; when the env exposes its layout (``env.obs_builder.slices["weights"]``) the wrapper
writes the new α into that observation, so the policy sees the weights that govern its
next reward; otherwise that one observation shows the old α.

It reads only ``env.snapshot()``, ``env.meta_observation()`` and the step infos. Finished
UAV-episode dicts gain ``llm_calls``, ``llm_failures``, ``llm_mean_latency_s`` (mean
simulated latency of the flight's answered calls, None without any); the env already
reports ``alpha_1..3``. Every step's info gains ``haps_macro_step`` (bool),
``haps_macro_reward`` (mean R_T^HAPS over the last completed T_HAPS window, NaN before the
first), ``haps_directives`` (Z,) read-only (the wrapper replaces it, never writes into it, so
steps share one array until it changes), ``llm_edge_calls`` / ``llm_haps_calls`` (calls sent this
step) and ``llm_failures_step``.
"""

from __future__ import annotations

import logging
import math
import time
import uuid
from itertools import chain, repeat
from pathlib import Path
from typing import Any, Optional

import numpy as np

from .backends import make_backend
from .backends.base import Request, RequestBatch
from .edge_agent import EdgeAgents
from .haps_controller import HapsController
from .kernels import flights_end_kernel
from .prompts import DIRECTIVES, EDGE_ROLE_LINE
from .scheduler import (
    BackgroundLoop,
    BatchResolution,
    CallScheduler,
    CircuitBreaker,
    Resolution,
    interval_steps,
)
from .transcript import (
    SEGMENT_BYTES,
    TRANSCRIPT_NAME,
    PromptEncoder,
    TranscriptWriter,
    json_float,
    json_line,
    json_str,
    prompt_hash,
)

FAILURE_OUTCOMES = ("error", "late_dropped", "timeout")
log = logging.getLogger("hetnet_uav.cognition")


class CognitiveSwarmEnv:
    """Hierarchical LLM control around a ``SwarmEnv``.

    :param env: the environment (``SwarmEnv`` array API)
    :param cfg: root config (``method``, ``cognition``, ``llm``, ``scenario``, ``env``)
    :param run_dir: where ``llm_transcript.jsonl`` goes (None: kept in memory only)
    :param edge_backend, haps_backend: prebuilt backends instead of ``cfg.llm.*`` (tests)
    :param batch_calls: a tick's edge calls to a synchronous backend (rule, replay) in
        modeled latency go out, resolve and are recorded as one batch (same α, records and
        replay as one call at a time, which ``False`` keeps; :mod:`.scheduler`)
    """

    def __init__(self, env, cfg, run_dir: Optional[str | Path] = None, edge_backend=None, haps_backend=None,
                 batch_calls: bool = True):
        self.env, self.cfg = env, cfg
        # parse_weights' weights are on the simplex: the core env writes them unchecked
        self._write_parsed_weights = getattr(env, "set_parsed_weights", env.set_weights)
        self.batch_calls = bool(batch_calls)
        self._answer_json: dict[str, tuple] = {}  # answer text -> (parse, JSON of answer / parsed / outcome / failure)
        self._edge_prompt_json = PromptEncoder(EDGE_ROLE_LINE)  # the edge bodies follow it
        c = cfg.cognition
        self.edge_on, self.haps_on = bool(cfg.method.edge_llm), bool(cfg.method.haps_llm)
        self.num_uavs = int(env.num_uavs)
        self.dt_s = float(env.dt_s)
        self.n_llm = interval_steps(float(c.t_llm_s), self.dt_s)
        self.n_haps = interval_steps(float(c.t_haps_s), self.dt_s)
        self.edge = EdgeAgents(cfg, self.num_uavs)
        self.haps = HapsController(int(env.num_zones))
        self._loop: Optional[BackgroundLoop] = None
        self.edge_backend = (edge_backend or make_backend(cfg.llm.edge, "edge", c)) if self.edge_on else None
        self.haps_backend = (haps_backend or make_backend(cfg.llm.haps, "haps", c)) if self.haps_on else None
        if any(b is not None and b.is_async for b in (self.edge_backend, self.haps_backend)):
            self._loop = BackgroundLoop()
        self.edge_sched = (
            self._scheduler(self.edge_backend, float(c.t_edge_s), cfg.llm.edge) if self.edge_on else None
        )
        self.haps_sched = (
            self._scheduler(self.haps_backend, float(c.t_cloud_s), cfg.llm.haps) if self.haps_on else None
        )
        self.edge_breaker = self._breaker("edge", self.edge_backend)
        self.haps_breaker = self._breaker("haps", self.haps_backend)
        path = None
        if run_dir is not None and bool(c.get("write_transcript", True)):
            path = Path(run_dir) / TRANSCRIPT_NAME
        segment_mb = float(c.get("transcript_segment_mb", SEGMENT_BYTES / 2**20) or 0.0)
        self.transcript = TranscriptWriter(path, fast=True, segment_bytes=int(segment_mb * 2**20), background=True)
        m = self.num_uavs
        # per-flight LLM counters (emitted with the finished UAV-episode)
        self.flight_calls = np.zeros(m, dtype=np.int64)
        self.flight_failures = np.zeros(m, dtype=np.int64)
        self.flight_latency_sum_s = np.zeros(m)
        self.flight_latency_n = np.zeros(m, dtype=np.int64)
        # interval sums since the last edge tick
        self._int_reward = np.zeros(m)
        self._int_alpha = np.zeros((m, 3))
        self._int_start = np.zeros(m, dtype=np.int64)  # step the slot's interval sums started
        self._have_interval = np.zeros(m, dtype=bool)
        self._everyone = np.arange(m)
        self._caller_json = [f'{u}, "caller_name": "UAV-{u}"'.encode("utf-8") for u in range(m)]  # transcript
        self._no_crash = np.zeros(m, dtype=bool)
        self._no_crash.flags.writeable = False
        self._haps_reward_sum, self._haps_reward_n = 0.0, 0
        self.haps_macro_reward = math.nan
        self._set_directives(np.zeros(int(env.num_zones), dtype=np.int64))
        self.totals = {
            "edge_calls": 0,
            "edge_failures": 0,
            "haps_calls": 0,
            "haps_failures": 0,
            "discarded": 0,
            "edge_applied": 0,
            "haps_applied": 0,
            "edge_skipped": 0,  # requests not sent: the tier was degraded (circuit breaker)
            "haps_skipped": 0,
        }
        self.cognition_wall_s = 0.0  # wall time spent in this wrapper outside env.step
        self._flushed_count = 0
        # the α feature of the observation, patched when an answer lands (see module doc)
        slices = getattr(getattr(env, "obs_builder", None), "slices", None)
        self._alpha_slice = slices.get("weights") if isinstance(slices, dict) else None
        self._applied_idx: list[int] = []
        self.session = uuid.uuid4().hex[:8]  # tells apart wrappers appending to one transcript (train, eval)
        self._resets = 0
        self._closed = False

    def _breaker(self, tier: str, backend) -> CircuitBreaker:
        """The tier's circuit breaker; only network (asynchronous) backends can hang or fail."""
        c = self.cfg.cognition
        return CircuitBreaker(
            tier,
            failures=int(c.get("breaker_failures", 5)),
            wait_budget_s=float(c.get("breaker_wait_budget_s", 120.0)),
            retry_ticks=int(c.get("breaker_retry_ticks", 1)),
            max_retry_ticks=int(c.get("breaker_max_retry_ticks", 64)),
            enabled=backend is not None and bool(getattr(backend, "is_async", False)),
            logger=log,
        )

    def _scheduler(self, backend, latency_s: float, bcfg) -> CallScheduler:
        c = self.cfg.cognition
        retries = int(bcfg.get("max_retries", 0))
        budget = (
            float(bcfg.get("timeout_s", 30.0)) * (retries + 1)
            + float(bcfg.get("retry_backoff_s", 0.5)) * (2**retries)
            + float(c.get("wait_margin_s", 5.0))
        )
        return CallScheduler(
            backend, latency_s, self.dt_s, str(c.latency_mode), str(c.on_late), self._loop, budget
        )

    # ------------------------------------------------------------------ array API
    def __getattr__(self, name: str) -> Any:  # num_nodes, spaces, split_action, ...
        if name in ("env",):
            raise AttributeError(name)
        return getattr(self.env, name)

    @property
    def weights(self) -> np.ndarray:
        return self.env.weights

    def set_weights(self, alpha, idx=None) -> None:
        self.env.set_weights(alpha, idx)

    @property
    def step_count(self) -> int:
        return self.env.step_count

    @property
    def sim_time_s(self) -> float:
        return self.env.sim_time_s

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Reset the env; outstanding calls are discarded; memory D^m is kept."""
        obs, info = (
            self.env.reset(seed=seed, options=options) if options is not None else self.env.reset(seed=seed)
        )
        t0 = time.perf_counter()
        self.transcript.flush()  # deferred lines name the reset they belong to: made before it changes
        for sched in (self.edge_sched, self.haps_sched):
            if sched is not None:
                for r in sched.drain(0):
                    r.status = "discarded"
                    self._record(r, None, None)
        m = self.num_uavs
        for arr in (
            self.flight_calls,
            self.flight_failures,
            self.flight_latency_sum_s,
            self.flight_latency_n,
            self._int_reward,
            self._int_alpha,
            self._int_start,
            self._have_interval,
        ):
            arr[...] = 0
        self.edge.memory.abandon_open()
        self._resets += 1
        self._haps_reward_sum, self._haps_reward_n = 0.0, 0
        self.haps_macro_reward = math.nan
        self._set_directives(np.zeros(int(self.env.num_zones), dtype=np.int64))
        extra = self._ticks(0, np.zeros(m, dtype=bool))
        self._patch_obs(obs)
        info.update(extra)
        self.cognition_wall_s += time.perf_counter() - t0
        return obs, info

    def step(self, actions):
        obs, r_vec, terminated, truncated, info = self.env.step(actions)
        t0 = time.perf_counter()
        step = int(self.env.step_count)
        alpha = info.get("alpha")
        if alpha is None:
            alpha = np.asarray(self.env.weights)
        scalar = info.get("scalar_reward")
        if scalar is None:
            scalar = (np.asarray(r_vec, dtype=float) * alpha).sum(axis=1)
        self._int_reward += scalar
        self._int_alpha += alpha
        hr = info.get("haps_reward")
        if hr is not None:
            self._haps_reward_sum += float(hr)
            self._haps_reward_n += 1
        if np.count_nonzero(terminated) or np.count_nonzero(truncated):  # cheaper than .any()
            ended = np.logical_or(terminated, truncated)
            idx = np.flatnonzero(ended)
            self._end_flights(idx, info.get("episodes", ()), np.asarray(terminated, dtype=bool)[idx], step)
        else:
            ended = self._no_crash  # all False (read-only)
        if self._quiet_step(step):  # 19 of 20 steps: the info keys are the defaults
            info.update(self._quiet_extra)
        elif self._discards_only(step):  # flights ended with calls outstanding, nothing else due
            for br in self.edge_sched.resolve_batches(step):
                self._discard_batch(br)
            # not flushed here (a system call for ~3 records): they reach the file with the next
            # tick's or answer's records, a checkpoint's position() or close(), in the same order
            info.update(self._quiet_extra)  # what _ticks would return here: no call, tick or failure
        else:
            info.update(self._ticks(step, ended))
        if self._applied_idx:
            self._patch_obs(obs)
        self.cognition_wall_s += time.perf_counter() - t0
        return obs, r_vec, terminated, truncated, info

    # ------------------------------------------------------------------ internals
    def _end_flights(self, idx: np.ndarray, episodes, crashed: np.ndarray, step: int) -> None:
        """Flights of slots ``idx`` ended at ``step`` (``crashed``: terminated, not truncated)."""
        for ep in episodes:
            u = int(ep["uav"])
            ep["llm_calls"] = int(self.flight_calls[u])
            ep["llm_failures"] = int(self.flight_failures[u])
            n = int(self.flight_latency_n[u])
            ep["llm_mean_latency_s"] = float(self.flight_latency_sum_s[u] / n) if n else None
        if self.edge_sched is not None:
            self.edge_sched.discard(idx)
        mem = self.edge.memory
        if flights_end_kernel is not None and (mem.use_numba or not self.edge_on):
            # one compiled call for the lines below (the first work after the env step: cold caches)
            flights_end_kernel(
                np.asarray(idx, dtype=np.int64), int(step), np.asarray(crashed, dtype=bool),
                float(self.edge.rho_thresh), self._int_reward, self._int_alpha, self._int_start,
                np.asarray(self.env.weights, dtype=float), bool(self.edge_on), mem._open_slot, mem.weights,
                mem.outcome, mem.success, mem.valid, mem.usable, self.flight_calls, self.flight_failures,
                self.flight_latency_sum_s, self.flight_latency_n, self._have_interval,
            )
            return
        if self.edge_on:
            self.edge.close_interval(idx, self._int_reward[idx], crashed, self._mean_alpha(idx, step))
        for arr in (
            self.flight_calls,
            self.flight_failures,
            self.flight_latency_sum_s,
            self.flight_latency_n,
            self._int_reward,
            self._int_alpha,
            self._have_interval,
        ):
            arr[idx] = 0
        self._int_start[idx] = step

    def _patch_obs(self, obs) -> None:
        """Write newly applied weights into the α feature of the observation just returned."""
        if self._applied_idx:
            if self._alpha_slice is not None and isinstance(obs, np.ndarray) and obs.ndim == 2:
                idx = np.asarray(self._applied_idx, dtype=np.int64)
                obs[idx, self._alpha_slice] = np.asarray(self.env.weights)[idx]
            self._applied_idx = []

    def _mean_alpha(self, idx, step: int) -> np.ndarray:
        """Time-averaged α (k, 3) of slots ``idx`` since their interval started (None: all)."""
        start = self._int_start if idx is None else self._int_start[idx]
        total = self._int_alpha if idx is None else self._int_alpha[idx]
        steps = step - start
        if idx is not None and len(steps) <= 8:  # a few flights ended: per row, no array passes
            w = None
            a = np.empty((len(steps), 3))
            for r, n in enumerate(steps.tolist()):
                if n > 0:
                    a[r] = total[r] / n
                else:  # nothing accumulated yet: the weights in force
                    w = np.asarray(self.env.weights) if w is None else w
                    a[r] = w[idx[r]]
            return a
        a = total / np.maximum(steps, 1)[:, None]
        empty = steps == 0
        if np.count_nonzero(empty):  # nothing accumulated yet: the weights in force
            w = np.asarray(self.env.weights)
            a[empty] = (w if idx is None else w[np.asarray(idx)])[empty]
        return a

    def _quiet_step(self, step: int) -> bool:
        """No tick and no answer to decide at ``step``: the info keys are the defaults."""
        return (
            step % self.n_llm != 0
            and step % self.n_haps != 0
            and not (self.edge_sched is not None and self.edge_sched.has_work(step))
            and not (self.haps_sched is not None and self.haps_sched.has_work(step))
        )

    def _discards_only(self, step: int) -> bool:
        """At ``step`` only batched calls of ended flights are to be discarded (no tick, no
        answer due, no per-call ticket): :meth:`_ticks` would do nothing else."""
        return (
            self.edge_sched is not None
            and step % self.n_llm != 0
            and step % self.n_haps != 0
            and not (self.haps_sched is not None and self.haps_sched.has_work(step))
            and self.edge_sched.stale_batches_only(step)
        )

    def _flush_transcript(self) -> None:
        if self.transcript.count != self._flushed_count:
            self.transcript.flush()
            self._flushed_count = self.transcript.count

    def _set_directives(self, codes) -> None:
        d = np.array(codes, dtype=np.int64)
        d.flags.writeable = False
        self.haps_directives = d
        self._refresh_quiet()

    def _refresh_quiet(self) -> None:
        """The info keys of a quiet step (see :meth:`_quiet_step`), rebuilt when they change."""
        self._quiet_extra = {
            "llm_edge_calls": 0,
            "llm_haps_calls": 0,
            "haps_macro_step": False,
            "haps_macro_reward": self.haps_macro_reward,
            "haps_directives": self.haps_directives,
            "llm_failures_step": 0,
        }

    def _ticks(self, step: int, ended: np.ndarray) -> dict:
        extra: dict[str, Any] = {"llm_edge_calls": 0, "llm_haps_calls": 0, "haps_macro_step": False}
        fails_before = self.totals["edge_failures"] + self.totals["haps_failures"]
        if step % self.n_llm == 0:
            if step > 0 and self.edge_on:
                # crashed flights closed their experience when they ended: no crash in these intervals
                self.edge.close_interval(
                    self._everyone,
                    self._int_reward,
                    self._no_crash,
                    self._mean_alpha(None, step),
                )
                self._have_interval = ~np.asarray(ended, dtype=bool) & (step - self._int_start >= self.n_llm)
            snap = self.env.snapshot() if self.edge_on else None
            if self.edge_on:
                busy = self.edge_sched.busy_mask(self.num_uavs)
                tick = self.edge.tick(snap, self._int_reward, self._have_interval, busy)
                n_send = self.edge_breaker.allowance(int(tick.idx.size))  # degraded: fewer or none
                if n_send < tick.idx.size:
                    self.totals["edge_skipped"] += int(tick.idx.size) - n_send
                if n_send:
                    t_s = step * self.dt_s
                    send_idx = tick.idx[:n_send]
                    bodies = None if tick.bodies is None else tick.bodies[:n_send]
                    reqs = RequestBatch("edge", send_idx.tolist(), tick.prompts[:n_send], t_s, bodies=bodies)
                    if self.batch_calls and self.edge_sched.batchable:
                        b = self.edge_sched.submit_batch(reqs, step)
                        if bodies is not None and self.transcript.has_file:  # the records' prompt parts, now
                            b.prompt_parts = self._edge_prompt_json.plain_body_rests(bodies)
                    else:
                        self.edge_sched.submit(list(reqs), step)
                    self.flight_calls[send_idx] += 1
                    self.totals["edge_calls"] += len(reqs)
                    extra["llm_edge_calls"] = len(reqs)
            self._int_reward[:] = 0.0
            self._int_alpha[:] = 0.0
            self._int_start[:] = step
        if step % self.n_haps == 0:
            extra["haps_macro_step"] = True
            if self._haps_reward_n:
                self.haps_macro_reward = self._haps_reward_sum / self._haps_reward_n
            self._haps_reward_sum, self._haps_reward_n = 0.0, 0
            if self.haps_on and not self.haps_sched.busy(-1) and self.haps_breaker.allowance(1) == 0:
                self.totals["haps_skipped"] += 1  # degraded: the fallback (all zones Idle) stays in force
                self.env.apply_haps_directive(self.haps.fallback())
                self._set_directives(self.haps.fallback())
            elif self.haps_on and not self.haps_sched.busy(-1):
                meta = self.env.meta_observation()
                req = Request("haps", -1, self.haps.prompt(meta), step * self.dt_s, self.haps.num_zones)
                tk = self.haps_sched.submit([req], step)[0]
                tk.extra["haps_reward"] = self.haps_macro_reward
                self.totals["haps_calls"] += 1
                extra["llm_haps_calls"] = 1
        if self.edge_sched is not None:
            self.edge_sched.fast_fail = self.edge_breaker.state == "open"
            self._apply_edge(self.edge_sched.resolve(step))
            for br in self.edge_sched.resolve_batches(step):
                self._apply_edge_batch(br)
        if self.haps_sched is not None:
            self.haps_sched.fast_fail = self.haps_breaker.state == "open"
            self._apply_haps(self.haps_sched.resolve(step))
        self._flush_transcript()
        extra["haps_macro_reward"] = self.haps_macro_reward
        extra["haps_directives"] = self.haps_directives
        self._refresh_quiet()
        extra["llm_failures_step"] = (
            self.totals["edge_failures"] + self.totals["haps_failures"] - fails_before
        )
        return extra

    def _feed_breaker(self, breaker: CircuitBreaker, outcomes: list) -> None:
        """Tell the tier's breaker how a batch of resolved calls went: (ok, resolution, outcome) each."""
        if not outcomes:
            return
        fails = [(r, o) for ok, r, o in outcomes if not ok]
        self._feed_breaker_counts(breaker, len(outcomes) - len(fails), fails)

    @staticmethod
    def _feed_breaker_counts(breaker: CircuitBreaker, successes: int, fails: list) -> None:
        """:meth:`_feed_breaker` from the number of successes and the failed (resolution, outcome) pairs."""
        if not breaker.enabled or (successes == 0 and not fails):
            return
        now = time.perf_counter()
        wall = max((now - r.ticket.submit_wall_s for r, _ in fails), default=0.0)
        reason = ""
        if fails:
            r, o = fails[-1]
            reason = (r.completion.error if r.completion is not None and r.completion.error else None) or o
        breaker.record(successes, len(fails), wall, reason)

    def _apply_edge(self, resolutions: list[Resolution]) -> None:
        if not resolutions:
            return
        ok_idx, ok_w = [], []
        outcomes = []
        for r in resolutions:
            u = r.ticket.request.caller
            if r.status == "discarded":
                self.totals["discarded"] += 1
                self._record(r, None, None)
                continue
            parsed = None
            if r.status == "apply" and r.completion is not None and r.completion.text is not None:
                p = self.edge.parse(r.completion.text)
                outcome = p.status
                if p.ok:
                    parsed = p.weights
                    ok_idx.append(u)
                    ok_w.append(p.weights)
            elif r.status == "apply":
                outcome = "error"
            else:
                outcome = r.status
            failed = parsed is None
            outcomes.append((not failed, r, outcome))
            if failed:
                self.flight_failures[u] += 1
                self.totals["edge_failures"] += 1
                self._warn_failure("edge", r, outcome)
            if r.status == "apply":
                self.flight_latency_sum_s[u] += (r.step - r.ticket.request_step) * self.dt_s
                self.flight_latency_n[u] += 1
            self._record(r, outcome, None if parsed is None else [float(x) for x in parsed])
        self._feed_breaker(self.edge_breaker, outcomes)
        if ok_idx:
            self._write_parsed_weights(np.asarray(ok_w), np.asarray(ok_idx, dtype=np.int64))
            self._applied_idx.extend(ok_idx)
            self.totals["edge_applied"] += len(ok_idx)

    def _answer_info(self, text: str) -> tuple:
        """(parse, JSON text of ``answer``, ``parsed``, ``outcome``, ``failure``) of an edge answer
        as its record holds them (cached: answers repeat)."""
        info = self._answer_json.get(text)
        if info is None:
            p = self.edge.parse(text)
            parsed = "null" if p.weights is None else "[" + ", ".join(json_float(float(x)) for x in p.weights) + "]"
            info = (p, json_str(text), parsed, json_str(p.status), "false" if p.ok else "true")
            if len(self._answer_json) >= 4096:
                self._answer_json.clear()
            self._answer_json[text] = info
        return info

    def _discard_batch(self, br: BatchResolution) -> None:
        """:meth:`_apply_edge_batch` for calls of one batch that are all discarded (flights ended
        between ticks). To a file-only transcript their lines are deferred: made with the next
        write (or flush), where the code and the batch are warm, instead of on a step of their own."""
        if not (self.transcript.has_file and not self.transcript.keep and br.pos.size):
            self._apply_edge_batch(br)
            return
        self.totals["discarded"] += int(br.pos.size)
        self.transcript.defer_lines(lambda: self._discarded_lines(br), int(br.pos.size))

    def _discarded_lines(self, br: BatchResolution) -> list:
        """The transcript lines (chunks) of the discarded calls ``br``."""
        b, lines = br.batch, []
        line_of = self._batch_line_maker(b, br.step)
        comps = b.completions
        for i in br.pos.tolist():
            line_of(i, comps[i], None, lines, True)
        return lines

    def _apply_edge_batch(self, br: BatchResolution) -> None:
        """:meth:`_apply_edge` for the calls of one batch decided at ``br.step``: the same counters,
        weights (one ``env.set_parsed_weights``) and records, in submission order (one write)."""
        b, step = br.batch, br.step
        pos, disc = br.pos.tolist(), br.discarded.tolist()
        lines = [] if self.transcript.has_file else None
        dicts = [] if self.transcript.keep else None
        line_of = self._batch_line_maker(b, step) if lines is not None and pos else None
        if all(disc):  # flights that ended with their calls outstanding: their records only
            for i in pos:
                if line_of is not None:
                    line_of(i, b.completions[i], None, lines, True)
                if dicts is not None:
                    r = self._batch_resolution(b, i, "discarded", step)
                    dicts.append(self._record_dict(r, None, None))
            self.totals["discarded"] += len(pos)
            self.transcript.write_lines(lines, dicts, count=len(pos))
            return
        # the common case, records to the file only and plain prompt bodies: the lines by columns
        plain = line_of.plain if line_of is not None and dicts is None else None
        if plain is not None:
            rows, by_completion, ok_w, lines = self._plain_batch_lines(b, pos, disc, plain, line_of)
        else:
            rows, by_completion, ok_w = self._batch_rows(b, pos, disc, line_of, lines, dicts, step)
        comps = b.completions
        row_of = np.asarray(rows, dtype=np.int64).reshape(len(pos))
        self.totals["discarded"] += int(np.count_nonzero(row_of == -2))
        applied_pos = br.pos[row_of != -2]
        failed = np.flatnonzero(row_of == -1).tolist()
        fails = [(pos[j], b.requests.callers[pos[j]], by_completion[id(comps[pos[j]])][3]) for j in failed]
        self._count_batch_failures(b, step, fails, int(applied_pos.size) - len(fails))
        if applied_pos.size:
            applied = b.callers[applied_pos]
            np.add.at(self.flight_latency_sum_s, applied, (step - b.request_step) * self.dt_s)
            np.add.at(self.flight_latency_n, applied, 1)
        self.transcript.write_lines(lines, dicts, count=len(pos))
        ok = row_of >= 0
        if ok_w:
            ok_idx = b.callers[br.pos[ok]]
            self._write_parsed_weights(np.asarray(ok_w)[row_of[ok]], ok_idx)
            self._applied_idx.extend(ok_idx.tolist())
            self.totals["edge_applied"] += int(ok_idx.size)

    def _known(self, c, ok_w: list) -> tuple:
        """(answer info, parse, row in ``ok_w`` or -1, failure or None) of one completion; a
        parse with weights appends them to ``ok_w``."""
        text = c.text
        if text is None:
            return (None, None, -1, "error")
        info = self._answer_json.get(text) or self._answer_info(text)
        p = info[0]
        if p.weights is not None:
            ok_w.append(p.weights)
            return (info, p, len(ok_w) - 1, None)
        return (info, p, -1, p.status)

    def _batch_rows(self, b, pos: list, disc: list, line_of, lines, dicts, step: int) -> tuple:
        """Call by call: ``(rows, by_completion, ok_w)`` of the calls ``pos`` of batch ``b``
        (row of each call's weights in ``ok_w``, -1 failed, -2 discarded; ``id(completion) ->``
        :meth:`_known`), their lines appended to ``lines`` and their dicts to ``dicts``."""
        rows: list = []
        ok_w: list = []  # the distinct applied weights
        by_completion: dict = {}  # equal answers often share one completion (b holds them)
        comps = b.completions
        for i, discarded in zip(pos, disc):
            c = comps[i]
            if discarded:
                rows.append(-2)
                if line_of is not None:
                    line_of(i, c, None, lines, True)
                if dicts is not None:
                    r = self._batch_resolution(b, i, "discarded", step)
                    dicts.append(self._record_dict(r, None, None))
                continue
            known = by_completion.get(id(c))
            if known is None:
                known = by_completion[id(c)] = self._known(c, ok_w)
            info, p, row, _ = known
            rows.append(row)
            if line_of is not None:
                line_of(i, c, info, lines)
            if dicts is not None:
                parsed = None if p is None or p.weights is None else [float(x) for x in p.weights]
                outcome = "error" if p is None else p.status
                dicts.append(self._record_dict(self._batch_resolution(b, i, "apply", step), outcome, parsed))
        return rows, by_completion, ok_w

    def _plain_batch_lines(self, b, pos: list, disc: list, plain: tuple, line_of) -> tuple:
        """:meth:`_batch_rows` for a batch of plain prompt bodies with records to the file only,
        by columns: each of the seven chunks of the lines is one list built by C-level
        ``map``/``zip`` (no Python step per call), the calls' answers looked up once per
        distinct completion. Returns ``(rows, by_completion, ok_w, lines)``."""
        head, who, n_who, mid_p, plain_rests, sha_key, bodies, answer_tail = plain
        if b.prompt_parts is None:
            b.prompt_parts = plain_rests(bodies)  # (JSON rests, digests) of every call, once
        rests, shas = b.prompt_parts
        n = len(pos)
        if n == len(rests):  # every call of the batch (pos ascends)
            cs, rests_sel, shas_sel, callers = b.completions, rests, shas, b.requests.callers
        else:
            cs = list(map(b.completions.__getitem__, pos))
            rests_sel, shas_sel = list(map(rests.__getitem__, pos)), list(map(shas.__getitem__, pos))
            callers = list(map(b.requests.callers.__getitem__, pos))
        ids = list(map(id, cs))
        by_completion: dict = {}  # id(completion) -> _known(...)
        ok_w: list = []
        row_of: dict = {}
        tail_of: dict = {}
        for cid, c in dict(zip(ids, cs)).items():  # the distinct completions (few: answers repeat)
            known = by_completion[cid] = self._known(c, ok_w)
            row_of[cid], tail_of[cid] = known[2], answer_tail(c, known[0], False)
        rows = list(map(row_of.__getitem__, ids))
        tails = list(map(tail_of.__getitem__, ids))
        mids = [mid_p] * n
        if any(disc):  # flights that ended after this tick: their own middle and tail
            discarded_tail: dict = {}
            for j in [j for j, d in enumerate(disc) if d]:
                rows[j] = -2
                mids[j] = line_of.mid_discarded
                c = cs[j]
                t = discarded_tail.get(id(c))
                if t is None:
                    t = discarded_tail[id(c)] = answer_tail(c, None, True)
                tails[j] = t
        if n and b.callers.min() >= 0 and b.callers.max() < n_who:  # all in the per-UAV table
            whos = list(map(who.__getitem__, callers))
        else:
            whos = [who[u] if 0 <= u < n_who else line_of.who(u) for u in callers]
        lines = list(chain.from_iterable(zip(repeat(head, n), whos, mids, rests_sel, repeat(sha_key, n),
                                             shas_sel, tails)))
        return rows, by_completion, ok_w, lines

    @staticmethod
    def _batch_resolution(b, i: int, status: str, step: int) -> Resolution:
        """Call ``i`` of batch ``b`` as a per-call :class:`Resolution` (the rare paths, and in-memory records)."""
        t = b.ticket(i)
        return Resolution(t, t.completion, status, step)

    def _count_batch_failures(self, b, step: int, fails: list, successes: int) -> None:
        """Failure counters, warnings and the breaker for a batch's failed calls ``(pos, caller, outcome)``."""
        failed = []
        for i, u, outcome in fails:
            self.flight_failures[u] += 1
            self.totals["edge_failures"] += 1
            r = self._batch_resolution(b, i, "apply", step)
            self._warn_failure("edge", r, outcome)
            failed.append((r, outcome))
        self._feed_breaker_counts(self.edge_breaker, successes, failed)

    def _batch_line_maker(self, b, step: int):
        """``line(i, completion, answer_info, out, discarded=False)``: appends to ``out`` the
        transcript line of call ``i`` of batch ``b`` decided at ``step`` (the UTF-8 of
        ``json_line(self._record_dict(...))``, applied or discarded) in seven chunks, joined by
        the one write. What only the caller or only the answer decides is encoded once: per
        UAV for the run, per completion (equal answers share one) for the batch.

        ``line.who(u)``: the caller chunk of a slot outside the per-UAV table; ``line.plain``:
        when the batch carries plain prompt bodies, the parts of an applied call's line
        ``(head, caller table, its length, fields before the prompt, the batch's body encoder, hash key,
        bodies, answer_tail)`` for :meth:`_apply_edge_batch` to build it inline, else None."""
        enc = json_line  # constants through the encoder itself
        consts = b.line_consts
        if consts is None:  # what no step changes, once per batch (its flights end over several steps)
            backend = self.edge_backend
            head = (f'{{"session": {json_str(self.session)}, "reset": {int(self._resets)}, '
                    f'"tier": {json_str("edge")}, "caller": ').encode("utf-8")
            t = json_float(round(float(b.requests.sim_time_s), 9))
            wall = json_float(round(float(b.wall_latency_s), 6))
            backend_model = (f'"backend": {enc(getattr(backend, "name", None))[:-1]}, '
                             f'"model": {enc(getattr(backend, "model", None))[:-1]}, "attempts": ')
            consts = b.line_consts = (head, t, wall, backend_model, {})
        head, t, wall, backend_model, discarded_tails = consts  # id(completion) -> a discarded call's tail
        mid = f', "sim_time_s": {t}, "request_step": {b.request_step}, "resolved_step": {step}, '
        mid_applied = (mid + f'"applied_step": {step}, "prompt": ').encode("utf-8")
        mid_discarded = (mid + '"applied_step": null, "prompt": ').encode("utf-8")
        sim_latency = json_float(round(float((step - b.request_step) * self.dt_s), 9))
        callers, prompts, encode_prompt = b.requests.callers, b.requests.prompts, self._edge_prompt_json
        bodies = b.requests.bodies
        caller_json = self._caller_json
        tails: dict = {}  # id(completion) -> an applied call's bytes after the hash (b holds the completions)
        sha_key = b', "prompt_sha256": "'
        quote_sha_key = b'"' + sha_key  # after a plain body's rest, which leaves the prompt's string open

        def answer_tail(c, info, discarded: bool) -> bytes:
            if discarded:
                answer, parsed, outcome, failure = json_str(c.text), "null", '"discarded"', "false"
            elif info is None:  # no answer text: an error
                answer, parsed, outcome, failure = "null", "null", '"error"', "true"
            else:
                _, answer, parsed, outcome, failure = info
            attempts = c.attempts if type(c.attempts) is int else enc(c.attempts)[:-1]
            return (
                f'", "answer": {answer}, "error": {json_str(c.error)}, "parsed": {parsed}, '
                f'"outcome": {outcome}, "failure": {failure}, "wall_latency_s": {wall}, '
                f'"sim_latency_s": {"null" if discarded else sim_latency}, {backend_model}{attempts}}}\n'
            ).encode("utf-8")

        def who_other(u: int) -> bytes:
            return (f'{u}, "caller_name": "HAPS"' if u < 0 else f'{u}, "caller_name": "UAV-{u}"').encode("utf-8")

        def line(i: int, c, info, out: list, discarded: bool = False) -> None:
            u = callers[i]
            known = discarded_tails if discarded else tails  # a discarded tail names no step
            tail = known.get(id(c))
            if tail is None:
                tail = known[id(c)] = answer_tail(c, info, discarded)
            who = caller_json[u] if 0 <= u < len(caller_json) else who_other(u)
            # chunks, not concatenations: the one write joins them (each concatenation copies the line so far)
            if bodies is not None:  # the role line and a plain body: no escaping pass
                rest, sha = plain_rest(bodies[i]) if b.prompt_parts is None else (b.prompt_parts[0][i],
                                                                                  b.prompt_parts[1][i])
                mid_p = mid_discarded_p if discarded else mid_applied_p
                out += (head, who, mid_p, rest, quote_sha_key, sha, tail)
            else:
                prompt_json, sha = encode_prompt(prompts[i])
                out += (head, who, mid_discarded if discarded else mid_applied, prompt_json, sha_key,
                        sha.encode("ascii"), tail)

        line.who, line.plain, line.mid_discarded = who_other, None, None
        if bodies is not None:  # the prompt's JSON opens with the role line's: one chunk with the fields before it
            plain_rest, json_role = encode_prompt.plain_body_rest, encode_prompt.json_prefix
            plain_rests = encode_prompt.plain_body_rests
            mid_applied_p, mid_discarded_p = mid_applied + json_role, mid_discarded + json_role
            line.mid_discarded = mid_discarded_p
            # what an applied call's line is made of (the caller inlines it): see line()
            line.plain = (head, caller_json, len(caller_json), mid_applied_p, plain_rests, quote_sha_key,
                          bodies, answer_tail)
        return line

    def _warn_failure(self, tier: str, r: Resolution, outcome: str) -> None:
        """Log the 1st, 10th, 100th, ... failure of a tier (the run goes on, counting them)."""
        n = self.totals[f"{tier}_failures"]
        if n in (1, 10, 100) or n % 1000 == 0:
            c = r.completion
            detail = (c.error if c is not None and c.error else None) or outcome
            text = "" if c is None or c.text is None else f"; answer {c.text[:80]!r}"
            action = "the UAV keeps its last valid weights" if tier == "edge" else "all zones Idle"
            log.warning(
                "llm.%s: failure #%d (%s%s): %s. Check llm.%s.base_url and llm.%s.model if this repeats.",
                tier,
                n,
                detail,
                text,
                action,
                tier,
                tier,
            )

    def _apply_haps(self, resolutions: list[Resolution]) -> None:
        for r in resolutions:
            if r.status == "discarded":
                self.totals["discarded"] += 1
                self._record(r, None, None)
                continue
            parsed_names = None
            if r.status == "apply" and r.completion is not None and r.completion.text is not None:
                p = self.haps.parse(r.completion.text)
                outcome = p.status
                codes = p.directives if p.ok else None
            else:
                outcome = "error" if r.status == "apply" else r.status
                codes = None
            self._feed_breaker(self.haps_breaker, [(codes is not None, r, outcome)])
            if codes is None:
                self.totals["haps_failures"] += 1
                self._warn_failure("haps", r, outcome)
                codes = self.haps.fallback()
            else:
                parsed_names = [DIRECTIVES[int(d)] for d in codes]
                self.totals["haps_applied"] += 1
            self.env.apply_haps_directive(codes)
            self._set_directives(codes)
            self._record(r, outcome, parsed_names)

    def _record(self, r: Resolution, outcome: Optional[str], parsed) -> None:
        self.transcript.write(self._record_dict(r, outcome, parsed), flush=False)  # flushed once per step, see _ticks

    def _record_into(self, r: Resolution, outcome: Optional[str], parsed, lines, dicts) -> None:
        """The record of ``r`` appended to ``lines`` (encoded) and / or ``dicts`` (either may be None)."""
        rec = self._record_dict(r, outcome, parsed)
        if lines is not None:
            lines.append(json_line(rec).encode("utf-8"))
        if dicts is not None:
            dicts.append(rec)

    def _record_dict(self, r: Resolution, outcome: Optional[str], parsed) -> dict:
        """The transcript record of a decided call (fields: :mod:`.transcript`)."""
        t, c = r.ticket, r.completion
        req = t.request
        backend = self.edge_backend if req.tier == "edge" else self.haps_backend
        status = outcome if outcome is not None else r.status
        applied = r.status == "apply"
        rec = {
            "session": self.session,
            "reset": self._resets,
            "tier": req.tier,
            "caller": req.caller,
            "caller_name": "HAPS" if req.caller < 0 else f"UAV-{req.caller}",
            "sim_time_s": round(float(req.sim_time_s), 9),
            "request_step": t.request_step,
            "resolved_step": r.step,
            "applied_step": r.step if applied else None,
            "prompt": req.prompt,
            "prompt_sha256": prompt_hash(req.prompt),
            "answer": None if c is None else c.text,
            "error": None if c is None else c.error,
            "parsed": parsed,
            "outcome": status,
            "failure": bool(parsed is None and r.status != "discarded" and r.status != "unresolved"),
            "wall_latency_s": None if c is None else round(float(c.wall_latency_s), 6),
            "sim_latency_s": round(float((r.step - t.request_step) * self.dt_s), 9) if applied else None,
            "backend": getattr(backend, "name", None),
            "model": getattr(backend, "model", None),
            "attempts": None if c is None else c.attempts,
        }
        if req.tier == "haps":
            hr = t.extra.get("haps_reward")
            rec["haps_reward"] = hr if hr is not None and math.isfinite(hr) else None
        return rec

    # ------------------------------------------------------------------ reporting
    def tier_stats(self) -> dict:
        """Per tier that is on: ``calls, failures, skipped, degraded`` (times the breaker opened),
        ``recovered`` and ``state``."""
        out = {}
        for tier, on, br in (("edge", self.edge_on, self.edge_breaker), ("haps", self.haps_on, self.haps_breaker)):
            if on:
                out[tier] = {"calls": int(self.totals[f"{tier}_calls"]), "failures": int(self.totals[f"{tier}_failures"]),
                             "skipped": int(self.totals[f"{tier}_skipped"]), "degraded": int(br.opened),
                             "recovered": int(br.recovered), "state": br.state}
        return out

    def save_memory(self, path) -> None:
        """The edge agents' few-shot memory D^m -> ``path`` (``memory.npz``, part of a checkpoint)."""
        self.edge.memory.save(path)

    def load_memory(self, path) -> None:
        self.edge.memory.load(path)

    def stats(self) -> dict:
        """Run totals: calls, failures, applied answers, wall time waiting and in this layer."""
        out = dict(self.totals)
        out["wait_wall_s"] = sum(s.wait_wall_s for s in (self.edge_sched, self.haps_sched) if s is not None)
        out["cognition_wall_s"] = self.cognition_wall_s
        out["transcript_records"] = self.transcript.count
        return out

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        step = int(getattr(self.env, "step_count", 0))
        for sched in (self.edge_sched, self.haps_sched):
            if sched is not None:
                for r in sched.drain(step):
                    self._record(r, None, None)
        if self._loop is not None:
            self._loop.close(
                [b for b in (self.edge_backend, self.haps_backend) if b is not None and b.is_async]
            )
        self.transcript.close()
        fn = getattr(self.env, "close", None)
        if callable(fn):
            fn()

    def __del__(self):  # pragma: no cover - best effort
        try:
            if not self._closed and self._loop is not None:
                self._loop.close()
        except Exception:
            pass
