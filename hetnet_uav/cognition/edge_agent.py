"""The edge agents of all UAVs: semantic state, reflection trigger, few-shot retrieval,
prompt building and answer parsing (paper Sec. IV-B, IV-D, Algorithm 1).

Kinematic state used for retrieval: ``[x − x_target (3) [m], v · T_LLM (3) [m]]`` — the
position relative to the UAV's own target (so experiences carry over between missions) and
the distance the current velocity covers in one reflection interval, both in metres so
that one Euclidean distance weighs them alike.

Reflection trigger (``cognition.trigger``): ``threshold`` — the UAV's scalarized reward
summed over the last full interval is below rho_thresh, or its nearest neighbour is in the
Warning or Critical zone, or its link is in Hand-over, or (*return to transit*) it is Safe
and either its link is Stable while its weights still differ from the default α by more than
0.05, or its safety weight α3 is still more than 0.05 above the default's, whatever the link —
without these rules a UAV kept the safety weights of its first encounter for the rest of its
flight (measured: mean α1 0.46, α3 0.44 over evaluation flights, 3.5 calls per 60 s flight;
with the Stable rule alone, flights on a Degraded link that missed their targets still
averaged α3 0.40); ``always`` — every UAV, every tick. A UAV whose previous call is still outstanding
is not prompted again.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .backends.base import PrefixedTexts
from .kernels import example_codes_kernel, semantic_codes_kernel
from .memory import FewShotMemory
from .parsing import ParsedWeights, parse_weights
from .prompts import (
    EDGE_ROLE_LINE,
    EDGE_TASK,
    _edge_example,
    build_edge_prompt,
    edge_current_state,
    edge_examples_section,
    is_plain,
)
from .semantics import (
    HANDOVER,
    LINK_STATES,
    NEIGHBOUR_ZONES,
    SAFE,
    STABLE,
    TARGET_STATES,
    SemanticState,
    SemanticThresholds,
    discretize,
)

KIN_DIM = 6
CACHE_SIZE = 65536  # entries of each string / parse cache below (cleared when full)
_STATE_HEAD = tuple(f"[Current State]: Distance to target is {t}. " for t in TARGET_STATES)
_LINK_TAIL = tuple(f" is {lk}." for lk in LINK_STATES)
_NO_NEIGHBOUR = "No neighbor UAV is within sensing range (Safe zone)."
# the fixed words of a fast prompt body (numbers and UAV ids are plain too)
_PLAIN_PARTS = all(is_plain(s) for s in (*_STATE_HEAD, *_LINK_TAIL, *NEIGHBOUR_ZONES, _NO_NEIGHBOUR, EDGE_TASK,
                                         " Network link to ", "Neighbor UAV-", " is in the ", " zone (", "m)."))


@dataclass
class EdgeTick:
    """What one reflection tick produced."""

    idx: np.ndarray  # (R,) UAVs prompted
    prompts: Sequence[str]  # a list, or PrefixedTexts (the role line and the bodies; built when read)
    semantic: SemanticState
    triggered: np.ndarray  # (M,) bool, before removing busy UAVs
    # prompts[r] == EDGE_ROLE_LINE + bodies[r], each body plain (:func:`is_plain`), or None
    bodies: Optional[list[str]] = None


class EdgeAgents:
    """Edge reflection of all M UAVs.

    :param cfg: root config (``cognition``, ``scenario.d_safe_m``, ``env.observation``)
    :param num_uavs: M
    """

    def __init__(self, cfg, num_uavs: int):
        c = cfg.cognition
        self.num_uavs = int(num_uavs)
        self.th = SemanticThresholds.from_config(cfg)
        self.k = int(c.memory_k)
        self.trigger_mode = str(c.trigger)
        if self.trigger_mode not in ("threshold", "always"):
            raise ValueError(f"cognition.trigger={self.trigger_mode!r}; allowed: 'threshold', 'always'")
        self.rho_thresh = float(c.rho_thresh)
        self.t_llm_s = float(c.t_llm_s)
        from hetnet_uav.env.reward import RewardModel

        self.default_alpha = RewardModel(cfg.env.reward).default_alpha  # (3,) on the simplex
        self.memory = FewShotMemory(self.num_uavs, int(c.memory_size), KIN_DIM)
        self._everyone = np.arange(self.num_uavs)
        th = self.th
        self._sem_params = np.array(
            [th.sensing_range_m, th.d_safe_m, th.warning_factor * th.d_safe_m, th.wr_stable_mbps,
             th.target_near_m, th.target_far_m]
        )
        self.fast_prompts = True  # False: build prompts one at a time (the reference path)
        self._sentences: dict[int, str] = {}  # example code -> sentence
        self._lines: dict[bytes, str] = {}  # (K,) example codes -> examples line
        self._all_lines_plain = True  # every examples line built so far is plain (they are: fixed words, numbers)
        self._plain_names: tuple = (None, False)  # (node names, all plain)
        self._parsed: dict[str, ParsedWeights] = {}  # answer text -> parse

    # ------------------------------------------------------------------ state
    def kinematic_state(self, snap: dict) -> np.ndarray:
        """(M, 6) retrieval features (see module doc)."""
        pos = np.asarray(snap["pos_m"], dtype=float)
        kin = np.empty((pos.shape[0], KIN_DIM))
        np.subtract(pos, np.asarray(snap["target_m"], dtype=float), out=kin[:, :3])
        np.multiply(np.asarray(snap["vel_mps"], dtype=float), self.t_llm_s, out=kin[:, 3:])
        return kin

    def semantic_state(self, snap: dict) -> SemanticState:
        """L(o) of all UAVs from an env snapshot."""
        pos = np.asarray(snap["pos_m"], dtype=float)
        dist = snap.get("dist_to_target_m")
        if dist is None:
            dist = np.linalg.norm(np.asarray(snap["target_m"], dtype=float) - pos, axis=1)
        nearest = None
        if "neighbour_idx" in snap and "neighbour_dist_m" in snap:  # the env's sensing (same range)
            ids = np.asarray(snap["neighbour_idx"])
            if ids.ndim == 2 and ids.shape[1] >= 1:
                d = np.asarray(snap["neighbour_dist_m"], dtype=float)[:, 0]
                in_range = snap.get("neighbour_in_range")
                ok = np.isfinite(d) if in_range is None else np.asarray(in_range, dtype=bool)[:, 0]
                if semantic_codes_kernel is not None:
                    return self._semantic_compiled(ids[:, 0], d, ok, dist, snap)
                ok = ok & (d <= self.th.sensing_range_m)
                nearest = (np.where(ok, ids[:, 0], -1).astype(np.int64, copy=False), np.where(ok, d, np.inf))
        return discretize(pos, dist, snap["wr_mbps"], snap["serving"], self.th, nearest)

    def _semantic_compiled(self, nb_id, nb_dist, nb_ok, target_dist, snap: dict) -> SemanticState:
        """:meth:`semantic_state` in one compiled call (same numbers as ``discretize``)."""
        m = nb_id.shape[0]
        wr = np.asarray(snap["wr_mbps"], dtype=float)
        target_dist = np.asarray(target_dist, dtype=float)
        ids, dist = np.empty(m, dtype=np.int64), np.empty(m)
        zone, link, target = np.empty(m, dtype=np.int8), np.empty(m, dtype=np.int8), np.empty(m, dtype=np.int8)
        semantic_codes_kernel(
            np.asarray(nb_id, dtype=np.int64), nb_dist, nb_ok, wr, target_dist, self._sem_params,
            ids, dist, zone, link, target,
        )
        return SemanticState(
            neighbour_id=ids, neighbour_dist_m=dist, neighbour_zone=zone,
            serving=np.asarray(snap["serving"], dtype=np.int64), wr_mbps=wr, link_state=link,
            target_dist_m=target_dist, target_state=target,
        )

    def triggers(
        self, sem: SemanticState, interval_reward: np.ndarray, have_interval: np.ndarray,
        weights: np.ndarray | None = None,
    ) -> np.ndarray:
        """(M,) bool: which UAVs reflect at this tick (see module doc); ``weights (M, 3)`` the
        UAVs' current α (for the return-to-transit rule; None: rule off)."""
        if self.trigger_mode == "always":
            return np.ones(self.num_uavs, dtype=bool)
        low = np.asarray(have_interval, dtype=bool) & (
            np.asarray(interval_reward, dtype=float) < self.rho_thresh
        )
        near = sem.neighbour_zone != SAFE  # Warning or Critical
        trig = low | near | (sem.link_state == HANDOVER)
        if weights is not None:
            w = np.asarray(weights, dtype=float)
            off_default = np.abs(w - self.default_alpha).max(axis=1) > 0.05
            trig |= off_default & ~near & (sem.link_state == STABLE)
            # a past encounter's safety weight while Safe, whatever the link (a Degraded link is no trigger)
            trig |= ~near & (w[:, 2] > self.default_alpha[2] + 0.05)
        return trig

    # ------------------------------------------------------------------ memory
    def close_interval(
        self, idx: np.ndarray, outcome: np.ndarray, crashed: np.ndarray, weights: np.ndarray
    ) -> None:
        """Outcome of the open experiences of UAVs ``idx`` (see ``FewShotMemory.close``)."""
        self.memory.close(idx, outcome, crashed, weights, self.rho_thresh)

    # ------------------------------------------------------------------ one tick
    def tick(
        self, snap: dict, interval_reward: np.ndarray, have_interval: np.ndarray, busy: np.ndarray
    ) -> EdgeTick:
        """Open this interval's experiences and build the prompts of the reflecting UAVs.

        Call :meth:`close_interval` for the interval that just ended first.
        """
        sem = self.semantic_state(snap)
        kin = self.kinematic_state(snap)
        trig = self.triggers(sem, interval_reward, have_interval, snap.get("weights"))
        idx = np.flatnonzero(trig & ~np.asarray(busy, dtype=bool))
        if idx.size:  # retrieve before this tick's experiences take their ring-buffer slots
            slots, found = self.memory.retrieve(idx, kin[idx], self.k)
        self.memory.open(self._everyone, kin, sem.neighbour_zone, sem.link_state, sem.target_state)
        if idx.size == 0:
            return EdgeTick(idx, [], sem, trig)
        if self.fast_prompts:
            prompts, bodies = self._prompts_fast(idx, sem, slots, found, snap["node_names"])
            return EdgeTick(idx, prompts, sem, trig, bodies)
        return EdgeTick(idx, self._prompts_reference(idx, sem, slots, found, snap["node_names"]), sem, trig)

    def _prompts_reference(self, idx, sem: SemanticState, slots, found, names) -> list[str]:
        """Prompts of UAVs ``idx`` (R,), one at a time through :mod:`.prompts` (the reference
        of :meth:`_prompts_fast`)."""
        mem = self.memory
        # gather everything per prompt as Python scalars at once (vectorized), then format
        rows = idx[:, None]
        ex_w = np.round(mem.weights[rows, slots], 2).tolist()  # (R, K, 3)
        ex_n = mem.neighbour_zone[rows, slots].tolist()
        ex_l = mem.link_state[rows, slots].tolist()
        found_l = found.tolist()
        tgt, nid = sem.target_state[idx].tolist(), sem.neighbour_id[idx].tolist()
        nzone, ndist = sem.neighbour_zone[idx].tolist(), sem.neighbour_dist_m[idx].tolist()
        serv, link = sem.serving[idx].tolist(), sem.link_state[idx].tolist()
        prompts = []
        for r in range(idx.size):
            state = edge_current_state(tgt[r], nid[r], nzone[r], ndist[r], names[serv[r]], link[r])
            examples = [
                _edge_example(ex_n[r][j], ex_l[r][j], *ex_w[r][j])
                for j in range(len(found_l[r]))
                if found_l[r][j]
            ]
            prompts.append(build_edge_prompt(state, examples))
        return prompts

    def _example_codes(self, idx, slots, found) -> np.ndarray | None:
        """(R, K) int code of each retrieved example (neighbour, link, weights in hundredths;
        -1 where none was found), or None when a weight is outside [0, 1] (codes would clash).

        ``rint(w * 100) / 100`` is exactly ``np.round(w, 2)``, what the prompt prints."""
        mem = self.memory
        if example_codes_kernel is not None and mem.use_numba:  # one compiled pass (same codes)
            codes = np.empty(slots.shape, dtype=np.int64)
            ok = example_codes_kernel(np.ascontiguousarray(idx, dtype=np.int64), np.ascontiguousarray(slots),
                                      np.ascontiguousarray(found), mem.weights, mem.neighbour_zone, mem.link_state,
                                      codes)
            return codes if ok else None
        rows = idx[:, None]
        w = np.rint(mem.weights[rows, slots] * 100.0)  # (R, K, 3)
        ok = found[:, :, None]
        if not bool(((w >= 0.0) & (w <= 100.0) | ~ok).all()):
            return None
        w = np.where(ok, w, 0.0).astype(np.int64)
        codes = (mem.neighbour_zone[rows, slots].astype(np.int64) * 3 + mem.link_state[rows, slots]) * 101
        codes = ((codes + w[:, :, 0]) * 101 + w[:, :, 1]) * 101 + w[:, :, 2]
        return np.where(found, codes, -1)

    def _examples_line(self, key: bytes) -> str:
        """The ``[Historical Example(s)]`` line of one prompt from its (K,) int64 example codes
        as bytes (cached; bytes keys, unlike tuples, are no work for the garbage collector)."""
        line = self._lines.get(key)
        if line is None:
            sentences = []
            for c in np.frombuffer(key, dtype=np.int64).tolist():
                if c < 0:
                    continue
                s = self._sentences.get(c)
                if s is None:
                    c3, w3 = divmod(c, 101)
                    c2, w2 = divmod(c3, 101)
                    nl, w1 = divmod(c2, 101)
                    s = self._sentences[c] = _edge_example(nl // 3, nl % 3, w1 / 100, w2 / 100, w3 / 100)
                sentences.append(s)
            for cache in (self._lines, self._sentences):
                if len(cache) >= CACHE_SIZE:
                    cache.clear()
            line = self._lines[key] = edge_examples_section(sentences)
            if not is_plain(line):
                self._all_lines_plain = False
        return line

    def _prompts_fast(self, idx, sem: SemanticState, slots, found, names) -> tuple[list[str], Optional[list[str]]]:
        """The same prompts as :meth:`_prompts_reference` and their bodies (after the role line;
        None unless all are plain): example lines cached by their codes (few distinct ones),
        the state line from one f-string per UAV."""
        codes = self._example_codes(idx, slots, found)
        if codes is None:
            return self._prompts_reference(idx, sem, slots, found, names), None
        tgt, nid = sem.target_state[idx].tolist(), sem.neighbour_id[idx].tolist()
        nzone, ndist = sem.neighbour_zone[idx].tolist(), sem.neighbour_dist_m[idx].tolist()
        serv, link = sem.serving[idx].tolist(), sem.link_state[idx].tolist()
        head, tail, zones, line = _STATE_HEAD, _LINK_TAIL, NEIGHBOUR_ZONES, self._examples_line
        raw, width = np.ascontiguousarray(codes, dtype=np.int64).tobytes(), 8 * codes.shape[1]
        cached = self._lines.get  # a hit without the call (few distinct lines)
        examples = [cached(raw[a:a + width]) or line(raw[a:a + width]) for a in range(0, len(raw), width)]
        bodies = [
            f"{head[t]}{_NO_NEIGHBOUR if n < 0 else f'Neighbor UAV-{n} is in the {zones[z]} zone ({d:.1f}m).'}"
            f" Network link to {names[s]}{tail[k]}\n{e}\n{EDGE_TASK}"
            for t, n, z, d, s, k, e in zip(tgt, nid, nzone, ndist, serv, link, examples)
        ]
        plain = _PLAIN_PARTS and self._all_lines_plain and self._names_plain(names)
        return PrefixedTexts(EDGE_ROLE_LINE, bodies), bodies if plain else None

    def _names_plain(self, names) -> bool:
        """Every node name is plain (:func:`is_plain`; cached for the last list of names)."""
        key = tuple(names)
        if key != self._plain_names[0]:
            self._plain_names = (key, all(is_plain(str(n)) and "\n" not in str(n) for n in key))
        return self._plain_names[1]

    def parse(self, answer) -> ParsedWeights:
        """:func:`parse_weights`, cached by answer text (answers repeat: few distinct weight
        vectors); the cached weights are read-only."""
        p = self._parsed.get(answer) if isinstance(answer, str) else None
        if p is None:
            p = parse_weights(answer)
            if isinstance(answer, str):
                if p.weights is not None:
                    p.weights.flags.writeable = False
                if len(self._parsed) >= CACHE_SIZE:
                    self._parsed.clear()
                self._parsed[answer] = p
        return p

