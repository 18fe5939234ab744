"""``CognitiveSwarmEnv``: the two LLM tiers around a ``SwarmEnv`` (same array API).

Per control step (T_fast): the wrapped env steps; interval sums (scalarized reward, α) advance;
at T_LLM ticks the triggered edge agents are prompted and at T_HAPS ticks the HAPS controller,
all prompts of a tick at once; answers whose time has come (:mod:`.scheduler`) are parsed and
applied (``env.set_parsed_weights`` / ``env.apply_haps_directive``) after the step that reaches
k + n, so the transition starting at k + n is the first they govern; the α feature of the
observation returned at k + n is patched when the env exposes it
(``env.obs_builder.slices["weights"]``). It reads only ``env.snapshot()``,
``env.meta_observation()`` and the step infos. Outputs (episode keys ``llm_calls``,
``llm_failures``, ``llm_mean_latency_s``; info keys ``haps_macro_step``, ``haps_macro_reward``,
``haps_directives`` (read-only, replaced when it changes), ``llm_edge_calls``, ``llm_haps_calls``,
``llm_failures_step``; the transcript): docs/modeling/cognition.md.
"""

from __future__ import annotations

import logging
import math
import time
import uuid
from pathlib import Path
from typing import Any, Optional

import numpy as np

from .backends import make_backend
from .backends.base import Request, RequestBatch
from .edge_agent import EdgeAgents
from .haps_controller import HapsController
from .prompts import DIRECTIVES, EDGE_ROLE_LINE
from .records import BatchEncoder, record
from .scheduler import BackgroundLoop, BatchResolution, CallScheduler, CircuitBreaker, Resolution
from .scheduler import interval_steps
from .transcript import SEGMENT_BYTES, TRANSCRIPT_NAME, TranscriptWriter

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
        self.edge_sched = self.haps_sched = None
        if self.edge_on:
            self.edge_sched = self._scheduler(self.edge_backend, float(c.t_edge_s), cfg.llm.edge)
        if self.haps_on:
            self.haps_sched = self._scheduler(self.haps_backend, float(c.t_cloud_s), cfg.llm.haps)
        self.edge_breaker = self._breaker("edge", self.edge_backend)
        self.haps_breaker = self._breaker("haps", self.haps_backend)
        write = run_dir is not None and bool(c.get("write_transcript", True))
        segment_mb = float(c.get("transcript_segment_mb", SEGMENT_BYTES / 2**20) or 0.0)
        self.transcript = TranscriptWriter(Path(run_dir) / TRANSCRIPT_NAME if write else None, fast=True,
                                           segment_bytes=int(segment_mb * 2**20), background=True)
        m = self.num_uavs
        # per-flight LLM counters (emitted with the finished UAV-episode), columns of one array so
        # that a flight's end zeroes its row at once: calls, failures, latency sum [s], answered calls
        self._flight = np.zeros((m, 4))
        self.flight_calls, self.flight_failures = self._flight[:, 0], self._flight[:, 1]
        self.flight_latency_sum_s, self.flight_latency_n = self._flight[:, 2], self._flight[:, 3]
        self._interval = np.zeros((m, 4))  # sums since the last edge tick: scalarized reward, α (3)
        self._int_reward, self._int_alpha = self._interval[:, 0], self._interval[:, 1:]
        self._int_start = np.zeros(m, dtype=np.int64)  # step the slot's interval sums started
        self._have_interval = np.zeros(m, dtype=bool)
        self._everyone = np.arange(m)
        self._batch_lines = BatchEncoder(EDGE_ROLE_LINE, m)  # the records of batched edge calls
        self._prompts_of: dict[int, tuple] = {}  # request step -> its batch's prompt fields (records)
        self._no_crash = np.zeros(m, dtype=bool)
        self._no_crash.flags.writeable = False
        self._haps_reward_sum, self._haps_reward_n = 0.0, 0
        self.haps_macro_reward = math.nan
        self._set_directives(np.zeros(int(env.num_zones), dtype=np.int64))
        # *_skipped: requests not sent, the tier was degraded (circuit breaker)
        self.totals = dict.fromkeys(("edge_calls", "edge_failures", "haps_calls", "haps_failures",
                                     "discarded", "edge_applied", "haps_applied", "edge_skipped",
                                     "haps_skipped"), 0)
        self.cognition_wall_s = 0.0  # wall time spent in this wrapper outside env.step
        self._flushed_count = self._unflushed_discards = 0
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
        return CircuitBreaker(tier, failures=int(c.get("breaker_failures", 5)),
                              wait_budget_s=float(c.get("breaker_wait_budget_s", 120.0)),
                              retry_ticks=int(c.get("breaker_retry_ticks", 1)),
                              max_retry_ticks=int(c.get("breaker_max_retry_ticks", 64)),
                              enabled=backend is not None and bool(getattr(backend, "is_async", False)),
                              logger=log)

    def _scheduler(self, backend, latency_s: float, bcfg) -> CallScheduler:
        c = self.cfg.cognition
        retries = int(bcfg.get("max_retries", 0))
        budget = (float(bcfg.get("timeout_s", 30.0)) * (retries + 1)  # the backend's own give-up time
                  + float(bcfg.get("retry_backoff_s", 0.5)) * (2**retries)
                  + float(c.get("wait_margin_s", 5.0)))
        return CallScheduler(backend, latency_s, self.dt_s, str(c.latency_mode), str(c.on_late), self._loop,
                             budget)

    # ------------------------------------------------------------------ array API
    def __getattr__(self, name: str) -> Any:  # num_nodes, spaces, split_action, ...
        if name == "env":  # not set yet (unpickling): no recursion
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
        if options is None:
            obs, info = self.env.reset(seed=seed)
        else:
            obs, info = self.env.reset(seed=seed, options=options)
        t0 = time.perf_counter()
        for sched in (self.edge_sched, self.haps_sched):
            if sched is not None:
                for r in sched.drain(0):
                    r.status = "discarded"
                    self._record(r, None, None)
        m = self.num_uavs
        for arr in (self._flight, self._interval, self._int_start, self._have_interval):
            arr[...] = 0
        self.edge.memory.abandon_open()
        self._prompts_of.clear()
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
        elif self._discards_only(step):  # flights ended with calls outstanding, nothing else to decide
            for br in self.edge_sched.resolve_batches(step):
                self._apply_edge_batch(br)  # their records, flushed with the next step that decides more
            self._unflushed_discards = self.transcript.count - self._flushed_count
            info.update(self._quiet_extra)  # no call, tick or failure: what _ticks would return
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
        if self.edge_on:
            self._close_intervals(idx, crashed, step)
        for arr in (self._flight, self._interval, self._have_interval):
            arr[idx] = 0
        self._int_start[idx] = step

    def _close_intervals(self, idx, crashed: np.ndarray, step: int) -> None:
        """The edge agents' open experiences of slots ``idx`` end at ``step`` (a tick, or their flights)."""
        self.edge.memory.close_flights(idx, self._int_reward, self._int_alpha, self._int_start, step,
                                       self.env.weights, crashed, self.edge.rho_thresh)

    def _patch_obs(self, obs) -> None:
        """Write newly applied weights into the α feature of the observation just returned."""
        if self._applied_idx:
            if self._alpha_slice is not None and isinstance(obs, np.ndarray) and obs.ndim == 2:
                idx = np.asarray(self._applied_idx, dtype=np.int64)
                obs[idx, self._alpha_slice] = np.asarray(self.env.weights)[idx]
            self._applied_idx = []

    def _quiet_step(self, step: int) -> bool:
        """No tick and no answer to decide at ``step``: the info keys are the defaults."""
        return (step % self.n_llm != 0 and step % self.n_haps != 0
                and not (self.edge_sched is not None and self.edge_sched.has_work(step))
                and not (self.haps_sched is not None and self.haps_sched.has_work(step)))

    def _discards_only(self, step: int) -> bool:
        """At ``step`` the tick pass would only discard batched calls of ended flights."""
        return (self.edge_sched is not None and step % self.n_llm != 0 and step % self.n_haps != 0
                and not (self.haps_sched is not None and self.haps_sched.has_work(step))
                and self.edge_sched.stale_batches_only(step))

    def _set_directives(self, codes) -> None:
        d = np.array(codes, dtype=np.int64)
        d.flags.writeable = False
        self.haps_directives = d
        self._refresh_quiet()

    def _refresh_quiet(self) -> None:
        """The info keys of a quiet step (see :meth:`_quiet_step`), rebuilt when they change."""
        self._quiet_extra = dict(llm_edge_calls=0, llm_haps_calls=0, haps_macro_step=False,
                                 haps_macro_reward=self.haps_macro_reward,
                                 haps_directives=self.haps_directives, llm_failures_step=0)

    def _ticks(self, step: int, ended: np.ndarray) -> dict:
        extra: dict[str, Any] = {"llm_edge_calls": 0, "llm_haps_calls": 0, "haps_macro_step": False}
        fails_before = self.totals["edge_failures"] + self.totals["haps_failures"]
        discarded_before = self.totals["discarded"]
        if step % self.n_llm == 0:
            if step > 0 and self.edge_on:
                # crashed flights closed their experience when they ended: no crash in these intervals
                self._close_intervals(self._everyone, self._no_crash, step)
                self._have_interval = ~np.asarray(ended, dtype=bool) & (step - self._int_start >= self.n_llm)
            if self.edge_on:
                extra["llm_edge_calls"] = self._edge_tick(step)
            self._interval[:] = 0.0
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
        for sched, breaker in ((self.edge_sched, self.edge_breaker), (self.haps_sched, self.haps_breaker)):
            if sched is not None:  # a degraded tier is not waited for; a failing one only up to its budget
                sched.fast_fail, sched.wait_cap_s = breaker.state == "open", breaker.remaining_budget_s()
        if self.edge_sched is not None:
            self._apply_edge(self.edge_sched.resolve(step))
            for br in self.edge_sched.resolve_batches(step):
                self._apply_edge_batch(br)
        if self.haps_sched is not None:
            self._apply_haps(self.haps_sched.resolve(step))
        # the step's records reach the file together; discards alone (flights that ended between
        # ticks) wait for the next flush, at most T_LLM later (a checkpoint's position() flushes)
        self._unflushed_discards += self.totals["discarded"] - discarded_before
        if self.transcript.count - self._flushed_count > self._unflushed_discards:
            self.transcript.flush()
            self._flushed_count, self._unflushed_discards = self.transcript.count, 0
        extra["haps_macro_reward"] = self.haps_macro_reward
        extra["haps_directives"] = self.haps_directives
        self._refresh_quiet()
        fails_after = self.totals["edge_failures"] + self.totals["haps_failures"]
        extra["llm_failures_step"] = fails_after - fails_before
        return extra

    def _edge_tick(self, step: int) -> int:
        """The edge agents whose reflection triggers at this T_LLM tick are prompted (all at once);
        returns the number of calls sent."""
        busy = self.edge_sched.busy_mask(self.num_uavs)
        tick = self.edge.tick(self.env.snapshot(), self._int_reward, self._have_interval, busy)
        n_send = self.edge_breaker.allowance(int(tick.idx.size))  # degraded: fewer or none
        self.totals["edge_skipped"] += int(tick.idx.size) - n_send
        if not n_send:
            return 0
        send_idx = tick.idx[:n_send]
        bodies = None if tick.bodies is None else tick.bodies[:n_send]
        reqs = RequestBatch("edge", send_idx.tolist(), tick.prompts[:n_send], step * self.dt_s, bodies=bodies)
        if self.batch_calls and self.edge_sched.batchable:
            self.edge_sched.submit_batch(reqs, step)
            if not self.transcript.keep:  # the records' prompt fields, made while the prompts are in cache
                self._prompts_of[step] = self._batch_lines.prompt_groups_of(reqs)
        else:
            self.edge_sched.submit(list(reqs), step)
        self.flight_calls[send_idx] += 1
        self.totals["edge_calls"] += len(reqs)
        return len(reqs)

    def _edge_parse(self, status: str, c) -> tuple:
        """``(outcome, parsed weights (3,) or None)`` of an edge call with scheduler ``status``
        and completion ``c`` (None: no answer)."""
        if status == "apply" and c is not None and c.text is not None:
            p = self.edge.parse(c.text)
            return p.status, (tuple(float(x) for x in p.weights) if p.ok else None)
        return ("error" if status == "apply" else status), None

    def _edge_failed(self, u: int, r: Resolution, outcome: str) -> None:
        self.flight_failures[u] += 1
        self.totals["edge_failures"] += 1
        self._warn_failure("edge", r, outcome)

    def _apply_weights(self, idx: list, weights) -> None:
        """Weights (k, 3) to UAVs ``idx`` (k,), on the simplex (parsed)."""
        if idx:
            self._write_parsed_weights(np.asarray(weights), np.asarray(idx, dtype=np.int64))
            self._applied_idx.extend(idx)
            self.totals["edge_applied"] += len(idx)

    def _apply_edge(self, resolutions: list[Resolution]) -> None:
        """Parse, count, apply and record per-call edge resolutions."""
        ok_idx, ok_w, fails = [], [], []
        for r in resolutions:
            u = r.ticket.request.caller
            if r.status == "discarded":
                self.totals["discarded"] += 1
                self._record(r, None, None)
                continue
            outcome, parsed = self._edge_parse(r.status, r.completion)
            if parsed is None:
                fails.append((r, outcome))
                self._edge_failed(u, r, outcome)
            else:
                ok_idx.append(u)
                ok_w.append(parsed)
            if r.status == "apply":
                self.flight_latency_sum_s[u] += (r.step - r.ticket.request_step) * self.dt_s
                self.flight_latency_n[u] += 1
            self._record(r, outcome, parsed)
        self.edge_breaker.record_resolved(len(ok_idx), fails)
        self._apply_weights(ok_idx, ok_w)

    def _apply_edge_batch(self, br: BatchResolution) -> None:
        """:meth:`_apply_edge` for calls ``br.pos`` of one batch decided at ``br.step``: equal
        answers are parsed once; records in submission order, one write."""
        b, step = br.batch, br.step
        pos, disc = br.pos.tolist(), br.discarded.tolist()
        callers = [b.requests.callers[i] for i in pos]
        comps = [b.completions[i] for i in pos]
        # equal answers are parsed and encoded once: the distinct completion objects (a backend
        # shares them; C-fast by identity), then those by content
        row, by_content, distinct = {}, {}, []
        for key, c in {id(c): c for c in comps}.items():
            content = (c.text, c.error, c.attempts)
            if content not in by_content:
                by_content[content] = len(distinct)
                distinct.append(c)
            row[key] = by_content[content]
        answer_of = [row[id(c)] for c in comps]
        if all(disc):  # flights that ended with their calls outstanding: the records only
            self.totals["discarded"] += len(pos)
            self._record_batch(b, step, pos, callers, [(c, None, None) for c in distinct], answer_of, disc)
            return
        answers = [(c, *self._edge_parse("apply", c)) for c in distinct]  # (completion, outcome, parsed)
        good = [parsed is not None for _, _, parsed in answers]
        live = [j for j, d in enumerate(disc) if not d]  # the others' flights ended: discarded
        ok = [j for j in live if good[answer_of[j]]]
        fails = []
        for j in (j for j in live if not good[answer_of[j]]):
            c, outcome, _ = answers[answer_of[j]]
            fails.append((Resolution(b.ticket(pos[j]), c, "apply", step), outcome))
            self._edge_failed(callers[j], fails[-1][0], outcome)
        self.totals["discarded"] += len(pos) - len(live)
        self.edge_breaker.record_resolved(len(ok), fails)
        if live:  # a batch holds one call per UAV: its callers are distinct
            applied = np.asarray([callers[j] for j in live], dtype=np.int64)
            self.flight_latency_sum_s[applied] += (step - b.request_step) * self.dt_s
            self.flight_latency_n[applied] += 1
        self._record_batch(b, step, pos, callers, answers, answer_of, disc)
        if ok:  # the distinct weights, one row per call
            weights = np.asarray([(0.0, 0.0, 0.0) if parsed is None else parsed for _, _, parsed in answers])
            self._apply_weights([callers[j] for j in ok], weights[[answer_of[j] for j in ok]])

    def _record_batch(self, b, step: int, pos: list, callers: list, answers: list, answer_of: list,
                      disc: list) -> None:
        """The records of calls ``pos`` of batch ``b`` (see :meth:`_apply_edge_batch`)."""
        if self.transcript.keep:  # records kept in memory (tests): one dict each, the reference
            for i, k, d in zip(pos, answer_of, disc):
                _, outcome, parsed = answers[k]
                t = b.ticket(i)
                self._record(Resolution(t, t.completion, "discarded" if d else "apply", step),
                             None if d else outcome, None if d else parsed)
            return
        groups = self._prompts_of.get(b.request_step) or self._batch_lines.prompt_groups_of(b.requests)
        opening, texts, middle, digests = groups
        groups = opening, [texts[i] for i in pos], middle, [digests[i] for i in pos]
        if not b.n_open:  # the batch's last calls
            self._prompts_of.pop(b.request_step, None)
        lines = self._batch_lines.lines(self.session, self._resets, callers, groups, b.request_step, step,
                                        b.requests.sim_time_s, b.wall_latency_s, self.dt_s, self.edge_backend,
                                        answers, answer_of, disc)
        self.transcript.write_lines(lines, count=len(pos))

    def _warn_failure(self, tier: str, r: Resolution, outcome: str) -> None:
        """Log the 1st, 10th, 100th, ... failure of a tier (the run goes on, counting them)."""
        n = self.totals[f"{tier}_failures"]
        if n in (1, 10, 100) or n % 1000 == 0:
            c = r.completion
            detail = (c.error if c is not None and c.error else None) or outcome
            text = "" if c is None or c.text is None else f"; answer {c.text[:80]!r}"
            action = "the UAV keeps its last valid weights" if tier == "edge" else "all zones Idle"
            log.warning("llm.%s: failure #%d (%s%s): %s. Check llm.%s.base_url and llm.%s.model if this "
                        "repeats.", tier, n, detail, text, action, tier, tier)

    def _apply_haps(self, resolutions: list[Resolution]) -> None:
        for r in resolutions:
            if r.status == "discarded":
                self.totals["discarded"] += 1
                self._record(r, None, None)
                continue
            c = r.completion
            answered = r.status == "apply" and c is not None and c.text is not None
            p = self.haps.parse(c.text) if answered else None
            outcome = p.status if p is not None else ("error" if r.status == "apply" else r.status)
            ok = p is not None and p.ok
            self.haps_breaker.record_resolved(int(ok), [] if ok else [(r, outcome)])
            if ok:
                codes = p.directives
                self.totals["haps_applied"] += 1
            else:
                self.totals["haps_failures"] += 1
                self._warn_failure("haps", r, outcome)
                codes = self.haps.fallback()
            self.env.apply_haps_directive(codes)
            self._set_directives(codes)
            self._record(r, outcome, [DIRECTIVES[int(d)] for d in codes] if ok else None)

    def _record(self, r: Resolution, outcome: Optional[str], parsed) -> None:
        """The transcript record of a decided call (fields: :mod:`.transcript`), flushed with the step's."""
        t = r.ticket
        backend = self.edge_backend if t.request.tier == "edge" else self.haps_backend
        rec = record(self.session, self._resets, t.request, t.request_step, r.step, r.status, r.completion,
                     outcome, parsed, self.dt_s, backend, t.extra.get("haps_reward"))
        self.transcript.write(rec, flush=False)

    # ------------------------------------------------------------------ reporting
    def tier_stats(self) -> dict:
        """Per tier that is on: ``calls, failures, skipped, degraded`` (times the breaker opened),
        ``recovered`` and ``state``."""
        tiers = (("edge", self.edge_on, self.edge_breaker), ("haps", self.haps_on, self.haps_breaker))
        return {tier: {**{k: int(self.totals[f"{tier}_{k}"]) for k in ("calls", "failures", "skipped")},
                       "degraded": int(br.opened), "recovered": int(br.recovered), "state": br.state}
                for tier, on, br in tiers if on}

    def breaker_state(self) -> dict:
        """The circuit breakers' state (``{tier: state}``), for the next wrapper of the run."""
        return {"edge": self.edge_breaker.state_dict(), "haps": self.haps_breaker.state_dict()}

    def load_breaker_state(self, state: Optional[dict]) -> None:
        """Continue from another wrapper's :meth:`breaker_state` (evaluation after training)."""
        for tier, breaker in (("edge", self.edge_breaker), ("haps", self.haps_breaker)):
            if state and state.get(tier) is not None:
                breaker.load_state_dict(state[tier])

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
