"""Rule-based stand-in for the two LLM tiers. NOT an LLM.

It reads the same prompt text an LLM would get (no side channel to the simulator) and
answers in the same format, deterministically, so runs without a model server exercise
the whole cognitive path.

Edge mapping (α1 transit, α2 network, α3 safety), from the prompt's descriptors, derived
for the default reward scale (docs/modeling/env.md: transport ≈ 1 per step en route, WR / 20
Mbps ≈ 1–2 per step, safety = crash −100 and −10 × depth into the Warning zone). Following the
paper's reflection logic: safety up near neighbours, reliability up on Degraded / Hand-over,
transit otherwise; reliability never outweighs transit when the UAV is safe (raising α2 to
0.4–0.5 made agents chase rate instead of flying):

=====================  ==========================  =====================
neighbour zone          link                        weights
=====================  ==========================  =====================
Critical                any                         (0.1, 0.05, 0.85)
Warning                 any                         (0.6, 0.1, 0.3)  (safety doubled; see below)
Safe                    Hand-over                   (0.6, 0.25, 0.15)
Safe                    Degraded                    (0.6, 0.25, 0.15)
Safe                    Stable, target Near         (0.8, 0.05, 0.15)
Safe                    Stable, target Approaching  (0.77, 0.08, 0.15)  (≈ Table I's α, normalized)
Safe                    Stable, target Far          (0.77, 0.08, 0.15)
=====================  ==========================  =====================

The Warning row was the paper's example (0.2, 0.1, 0.7). With the shield on, no policy
collides, and on validation seed 2000 that row cost the ``train=paper`` hier_llm policy (seed 0,
edge tier only) 32.9 -> 26.8 Mbps and 0.0075 -> 0.0146 handovers per step against the default
alpha in the Warning zone (a quarter of all UAV-steps in the corridor); (0.6, 0.1, 0.3) still
doubles the safety weight (docs/modeling/cognition.md).

Few-shot examples whose (neighbour, link) descriptors equal the current ones are averaged
and blended in: ``w = (1 - β) w_table + β mean(w_examples)`` with β = ``rule_example_blend``.
The answer is ``[w1, w2, w3]`` with two decimals.

HAPS rules, from the prompt's load numbers (``cognition.haps_rule``):

- ``near_quota`` (the paper: "if n_c is close to Q_c"), f =
  ``cognition.haps_near_quota_fraction``: the HAPS is *congested* when its load n_H >= Q_H or
  its backhaul in use >= f·C_max; a TBS is *near quota* when n_c >= f·Q_c. Zone z of TBS c:
  **Offload** when c is near quota, the zone holds UAVs and some other node is not near
  quota; **Recall** when the HAPS is congested, c is not near quota and the zone holds UAVs;
  **Idle** otherwise.
- ``breach``: act only once a quota is exceeded. Zone z of TBS c: **Offload** when
  n_c > Q_c, the zone holds UAVs and some other node has room (n < Q); **Recall** when the
  HAPS is over quota (n_H > Q_H), c has room and the zone holds UAVs; **Idle** otherwise.
- ``offload`` (default): ``breach`` without Recall. A UAV sits on the HAPS because its TBS link
  is weak; recalled, it shares the TBS's bandwidth at a low SINR and the TBS's users lose more
  than the HAPS's gain. With the ``train=paper`` hier_llm policy of seed 0 (HAPS tier only,
  validation seeds 2000-2002) Recall moved 3.6 UAVs off the HAPS and cut the per-UAV rate on
  every TBS (e.g. 89 -> 68 and 32 -> 18 Mbps): 26.3 Mbps with ``breach``, 33.8 with
  ``offload``, 32.5 with the HAPS tier off.

At 20 UAVs on 5 nodes of quota 5 the nodes sit at 4–5 of 5, so ``near_quota`` offloads or
recalls nearly every zone at every T_HAPS tick (0 Idle in 300 directives of one evaluation).
On validation seeds 2000–2002 with the three ``train=paper`` hier_llm policies it keeps UAVs
off over-quota nodes best (30 % of steps against 45 % for ``breach`` and 50 % with the tier
off) and gives the highest R_T^HAPS (407 against 364 and 334), at a per-UAV comm cost
(24.1 against 25.3 and 28.0 Mbps); docs/modeling/cognition.md.
"""

from __future__ import annotations

import re
from operator import methodcaller
from typing import Optional

import numpy as np

from ..prompts import DIRECTIVES, EDGE_ROLE, EDGE_ROLE_LINE, format_weights
from .base import Completion, LLMBackend, PrefixedTexts, Request, RequestBatch

_STATE = re.compile(
    r"Distance to target is (Far|Approaching|Near)\. (?:Neighbor UAV-\d+ is in the "
    r"(Safe|Warning|Critical) zone \([^)]*\)|No neighbor UAV is within [^.]*)\. "
    r"Network link to \S+ is (Stable|Degraded|Hand-over)\."
)
_LOADS = re.compile(r"Node loads \(associated UAVs / quota\): ([^\n]*?)\. HAPS backhaul")
_LOAD_ITEM = re.compile(r"(\S+) (\d+)/(\d+)")
_BACKHAUL = re.compile(r"HAPS backhaul in use: ([0-9.]+) of ([0-9.]+) Mbps")
_ZONE_ITEM = re.compile(r"Z(\d+) \((?:home (\S+)|no TBS)\) (\d+)")
_ZONES = re.compile(r"UAVs per zone: ([^\n]*)\.")

EDGE_TABLE = {  # (neighbour zone, link, target) -> weights; None = any
    ("Critical", None, None): (0.1, 0.05, 0.85),
    ("Warning", None, None): (0.6, 0.1, 0.3),
    ("Safe", "Hand-over", None): (0.6, 0.25, 0.15),
    ("Safe", "Degraded", None): (0.6, 0.25, 0.15),
    ("Safe", "Stable", "Near"): (0.8, 0.05, 0.15),
    ("Safe", "Stable", "Approaching"): (0.77, 0.08, 0.15),
    ("Safe", "Stable", "Far"): (0.77, 0.08, 0.15),
}


_TABLE_CACHE: dict = {}  # descriptors -> the table's weights
_TABLE_TEXTS: dict = {}  # descriptors -> the table's answer (no matching example)
_EXAMPLE_KEYS: dict = {}  # (neighbour, link) -> how a matching example starts


def _weights_answer(w) -> str:
    """Weights ``w`` (3,) normalized to sum 1, as the answer ``[a, b, c]`` (two decimals)."""
    total = w[0] + w[1] + w[2]
    return format_weights([round(x / total, 2) for x in w], brackets="[]")


def _line_starting(text: str, head: str):
    """The first line of ``text`` (split at "\\n") that starts with ``head``, or None; found
    without splitting the whole text."""
    if text.startswith(head):
        start = 0
    else:
        start = text.find("\n" + head)
        if start < 0:
            return None
        start += 1
    end = text.find("\n", start)
    return text[start:] if end < 0 else text[start:end]


_STATE_HEAD = "[Current State]"
_EXAMPLES_HEAD = "[Historical Example"
_EDGE_HEAD = EDGE_ROLE_LINE + _STATE_HEAD  # how the edge prompts of .prompts start
_EDGE_FAST_POS = len(EDGE_ROLE) + 1  # where their state line starts


def _edge_lines(prompt: str) -> tuple:
    """``(_line_starting(prompt, "[Current State]"), _line_starting(prompt, "[Historical Example"))``,
    found without scanning the role line when the prompt has the layout of
    :func:`..prompts.build_edge_prompt` (role, state, examples, task: the role line starts with
    neither head, so the next lines are the first that do)."""
    if not prompt.startswith(_EDGE_HEAD):
        return _line_starting(prompt, _STATE_HEAD), _line_starting(prompt, _EXAMPLES_HEAD)
    start = len(EDGE_ROLE) + 1
    end = prompt.find("\n", start)
    if end < 0:
        return prompt[start:], None
    state = prompt[start:end]
    if not prompt.startswith(_EXAMPLES_HEAD, end + 1):
        return state, _line_starting(prompt, _EXAMPLES_HEAD)
    stop = prompt.find("\n", end + 1)
    return state, prompt[end + 1:] if stop < 0 else prompt[end + 1:stop]


# The state line of a prompt with the layout of :func:`..prompts.build_edge_prompt`, followed by
# its examples line, in one anchored match after the role line: the groups are those of
# ``_STATE.search(state)`` (the pattern, matched at the line's start, fixes them).
_EDGE_FAST = re.compile(
    r"\[Current State\]: Distance to target is (Far|Approaching|Near)\. (?:Neighbor UAV-\d++ is in the "
    r"(Safe|Warning|Critical) zone \([^)\n]*+\)|No neighbor UAV is within [^.\n]*+)\. "
    r"Network link to \S++ is (Stable|Degraded|Hand-over)\.\n(?=\[Historical Example)"
)  # the examples line follows; its end is found by str.find (faster than a regex scan of it).
# Possessive runs (13 % faster): each run's class excludes the character after it, so giving
# characters back could never let the pattern match.

# :data:`_EDGE_FAST` with the examples line as a fourth group, for a batch of bodies (one ``map``
# of ``match`` and one of ``groups``, no Python step per body): the groups are the answer's key.
_EDGE_BATCH = re.compile(
    _EDGE_FAST.pattern.replace(r"\n(?=\[Historical Example)", r"\n(\[Historical Example[^\n]*+)")
)
assert _EDGE_BATCH.groups == 4, "the examples line's group"
_GROUPS = methodcaller("groups")


def table_weights(neighbour: str, link: str, target: str) -> np.ndarray:
    """The edge table above for one descriptor triple."""
    for (n, lk, t), w in EDGE_TABLE.items():
        if n == neighbour and lk in (None, link) and t in (None, target):
            return np.asarray(w, dtype=float)
    raise ValueError(f"no rule for neighbour={neighbour!r}, link={link!r}, target={target!r}")


class RuleEdgeBackend(LLMBackend):
    """Rule-based stand-in for the edge LLM (see module doc).

    The answer is a pure function of two prompt lines, ``[Current State]`` (only its three
    descriptors) and ``[Historical Example(s)]``, so answers are cached by (descriptors,
    examples line): exact, and bounded by ``cache_size`` entries (cleared when full).
    """

    name = "rule"
    recorded_delays = False  # answers now, never with a recorded delay

    def __init__(self, example_blend: float = 0.5, model: str = "rule-edge", cache_size: int = 65536):
        if not 0.0 <= example_blend <= 1.0:
            raise ValueError(f"rule_example_blend must be in [0, 1], got {example_blend}")
        self.blend, self.model = float(example_blend), model
        self.cache_size = int(cache_size)
        self._cache: dict[tuple, str] = {}
        self._completions: dict[str, Completion] = {}  # answer text -> one shared (frozen) Completion
        self._by_descriptors: dict[tuple, Completion] = {}  # _EDGE_BATCH groups -> its Completion
        # (descriptors, sums, count) of the matching examples -> answer
        self._blend_texts: dict[tuple, str] = {}

    def answer(self, prompt: str) -> str:
        return self._answer(prompt, _EDGE_FAST.match(prompt, _EDGE_FAST_POS) if prompt.startswith(_EDGE_HEAD) else None)

    def answer_body(self, body: str) -> str:
        """:meth:`answer` of the prompt ``EDGE_ROLE + "\\n" + body`` (a tick's batch carries
        its prompts so: the role line is fixed, the body is the rest of the same text)."""
        m = _EDGE_FAST.match(body)
        return self._answer(body, m) if m is not None else self.answer(EDGE_ROLE_LINE + body)

    def _answer(self, prompt: str, m) -> str:
        """The answer to ``prompt``; ``m``: the fast match of its state line, or None."""
        if m is not None:  # the built layout: one match (the same result as the general path below)
            target, neighbour, link = m.groups()
            neighbour = neighbour or "Safe"
            start = m.end()
            end = prompt.find("\n", start)
            examples = prompt[start:] if end < 0 else prompt[start:end]
        else:
            state, examples = _edge_lines(prompt)
            m = _STATE.search(prompt if state is None else state)
            if m is None:
                return "I cannot read the current state."
            target, neighbour, link = m.group(1), m.group(2) or "Safe", m.group(3)
        examples = (examples or "") if self.blend > 0.0 else ""
        key = (neighbour, link, target, examples)
        text = self._cache.get(key)
        if text is None:
            if len(self._cache) >= self.cache_size:
                self._cache.clear()
            text = self._cache[key] = self._weights_text(neighbour, link, target, examples)
        return text

    def _weights_text(self, neighbour: str, link: str, target: str, examples: str) -> str:
        """The table weights for the descriptors, blended with the matching examples, as ``[a, b, c]``.

        Cached below the answer cache (its misses are new examples lines): the table's text per
        descriptors, and the blend's text per (descriptors, sums of the matching examples, count)."""
        if self.blend > 0.0:
            key = _EXAMPLE_KEYS.get((neighbour, link))
            if key is None:
                key = _EXAMPLE_KEYS.setdefault(
                    (neighbour, link),
                    f"When Neighbor was {neighbour} and Link was {link}, optimal weights were (",
                )
            if key in examples:
                n, acc = 0, [0.0, 0.0, 0.0]
                for part in examples.split(key)[1:]:  # each matching example's "(a, b, c)"
                    vals = part[: part.index(")")].split(",")
                    acc = [a + float(v) for a, v in zip(acc, vals)]
                    n += 1
                blend_key = (neighbour, link, target, tuple(acc), n)
                text = self._blend_texts.get(blend_key)
                if text is None:
                    if len(self._blend_texts) >= self.cache_size:
                        self._blend_texts.clear()
                    b = self.blend
                    table = self._table(neighbour, link, target)
                    w = tuple((1.0 - b) * x + b * a / n for x, a in zip(table, acc))
                    text = self._blend_texts[blend_key] = _weights_answer(w)
                return text
        text = _TABLE_TEXTS.get((neighbour, link, target))
        if text is None:
            text = _TABLE_TEXTS.setdefault(
                (neighbour, link, target), _weights_answer(self._table(neighbour, link, target))
            )
        return text

    @staticmethod
    def _table(neighbour: str, link: str, target: str) -> tuple:
        w = _TABLE_CACHE.get((neighbour, link, target))
        if w is None:
            w = _TABLE_CACHE.setdefault(
                (neighbour, link, target), tuple(float(x) for x in table_weights(neighbour, link, target))
            )
        return w

    def complete(self, request: Request) -> Completion:
        return Completion(self.answer(request.prompt))

    def complete_batch(self, requests) -> list[Completion]:
        """:meth:`complete` of every request; equal answers share one (immutable) ``Completion``."""
        prompts = requests.prompts if isinstance(requests, RequestBatch) else [r.prompt for r in requests]
        if isinstance(prompts, PrefixedTexts) and prompts.prefix == EDGE_ROLE_LINE:
            out = self._complete_bodies(prompts.bodies)
            if out is not None:
                return out
        return [self._completion(self.answer(prompt)) for prompt in prompts]

    def _completion(self, text: str) -> Completion:
        """The one shared (frozen) ``Completion`` of answer ``text`` (bounded cache)."""
        c = self._completions.get(text)
        if c is None:
            if len(self._completions) >= self.cache_size:
                self._completions.clear()
            c = self._completions[text] = Completion(text)
        return c

    def _complete_bodies(self, bodies) -> Optional[list[Completion]]:
        """The completions of the prompts ``EDGE_ROLE_LINE + body``, by columns: one C-level
        ``map`` matches every body (:data:`_EDGE_BATCH`), one looks the descriptors up; the
        Python path (:meth:`_answer`) runs once per distinct (descriptors, examples line).
        None when a body does not have the built layout (the caller answers call by call)."""
        try:  # (target, neighbour or None, link, examples line); each match object freed at once
            keys = list(map(_GROUPS, map(_EDGE_BATCH.match, bodies)))
        except AttributeError:  # a body without the layout: no match, None.groups
            return None
        by_key = self._by_descriptors
        out = list(map(by_key.get, keys))
        for j in [j for j, c in enumerate(out) if c is None]:  # not seen yet
            c = by_key.get(keys[j])
            if c is None:
                if len(by_key) >= self.cache_size:
                    by_key.clear()
                c = by_key[keys[j]] = self._completion(self._answer(bodies[j], _EDGE_FAST.match(bodies[j])))
            out[j] = c
        return out


class RuleHapsBackend(LLMBackend):
    """Rule-based stand-in for the HAPS meta-controller LLM (see module doc)."""

    name = "rule"

    RULES = ("near_quota", "breach", "offload")

    def __init__(self, near_quota_fraction: float = 0.8, model: str = "rule-haps", rule: str = "offload"):
        if not 0.0 < near_quota_fraction <= 1.0:
            raise ValueError(f"haps_near_quota_fraction must be in (0, 1], got {near_quota_fraction}")
        if rule not in self.RULES:
            raise ValueError(f"haps_rule={rule!r}; allowed: {', '.join(self.RULES)}")
        self.f, self.model, self.rule = float(near_quota_fraction), model, rule

    def answer(self, prompt: str) -> str:
        loads_m, back_m, zones_m = _LOADS.search(prompt), _BACKHAUL.search(prompt), _ZONES.search(prompt)
        if loads_m is None or back_m is None or zones_m is None:
            return "I cannot read the meta-observation."
        loads = {name: (int(n), int(q)) for name, n, q in _LOAD_ITEM.findall(loads_m.group(1))}
        used, cap = float(back_m.group(1)), float(back_m.group(2))
        zones = _ZONE_ITEM.findall(zones_m.group(1))
        if self.rule in ("breach", "offload"):
            return self._breach(loads, zones, recall=self.rule == "breach")
        near = {name: n >= self.f * q for name, (n, q) in loads.items()}
        haps_n, haps_q = loads.get("HAPS", (0, 1))
        haps_congested = haps_n >= haps_q or used >= self.f * cap
        lines = []
        for k, node, count in zones:
            directive = "Idle"
            if node and node in loads and int(count) > 0:
                others_free = any(not v for name, v in near.items() if name != node)
                if near[node] and others_free:
                    directive = "Offload"
                elif haps_congested and not near[node]:
                    directive = "Recall"
            assert directive in DIRECTIVES
            lines.append(f"Z{k}: {directive}")
        return "\n".join(lines)

    @staticmethod
    def _breach(loads: dict, zones: list, recall: bool = True) -> str:
        """The ``breach`` rule (module doc): directives only where a quota is exceeded; without
        ``recall`` the ``offload`` rule (never Recall)."""
        over = {name: n > q for name, (n, q) in loads.items()}
        room = {name: n < q for name, (n, q) in loads.items()}
        lines = []
        for k, node, count in zones:
            directive = "Idle"
            if node and node in loads and int(count) > 0:
                if over[node] and any(room[name] for name in loads if name != node):
                    directive = "Offload"
                elif recall and over.get("HAPS", False) and room[node]:
                    directive = "Recall"
            lines.append(f"Z{k}: {directive}")
        return "\n".join(lines)

    def complete(self, request: Request) -> Completion:
        return Completion(self.answer(request.prompt))
