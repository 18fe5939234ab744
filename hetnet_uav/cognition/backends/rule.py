"""Rule-based stand-in for the two LLM tiers. NOT an LLM.

It reads the same prompt text an LLM would get (no side channel to the simulator) and answers
in the same format, deterministically, so runs without a model server exercise the whole
cognitive path. The edge table, the blend with matching few-shot examples and the HAPS rules
are described, with where each row comes from, in ``docs/modeling/cognition.md``.
"""

from __future__ import annotations

import re
from functools import lru_cache
from operator import methodcaller

import numpy as np

from ..prompts import format_weights
from .base import Completion, LLMBackend, PrefixedTexts, Request, RequestBatch

# the state line: its three descriptors (target, neighbour zone or none in range, link), and the
# examples line when it is the next one (as built: one match reads both)
_STATE = re.compile(
    r"^\[Current State\][^\n]*?Distance to target is (Far|Approaching|Near)\. (?:Neighbor UAV-\d+ is in the "
    r"(Safe|Warning|Critical) zone \([^)\n]*\)|No neighbor UAV is within [^.\n]*)\. "
    r"Network link to \S+ is (Stable|Degraded|Hand-over)\.[^\n]*(?:\n(\[Historical Example[^\n]*))?",
    re.MULTILINE,
)
_STATE_HEAD = "[Current State]"
_EXAMPLES_HEAD = "[Historical Example"
_EXAMPLES_LINE = "\n" + _EXAMPLES_HEAD
_KEY = methodcaller("group", 1, 2, 3, 4)  # a match -> (target, neighbour or None, link, examples or None)
_LOADS = re.compile(r"Node loads \(associated UAVs / quota\): ([^\n]*?)\. HAPS backhaul")
_LOAD_ITEM = re.compile(r"(\S+) (\d+)/(\d+)")
_BACKHAUL = re.compile(r"HAPS backhaul in use: ([0-9.]+) of ([0-9.]+) Mbps")
_ZONE_ITEM = re.compile(r"Z(\d+) \((?:home (\S+)|no TBS)\) (\d+)")
_ZONES = re.compile(r"UAVs per zone: ([^\n]*)\.")
UNREADABLE = "I cannot read the current state."

# (neighbour zone, link, target) -> (α1 transit, α2 network, α3 safety); None = any. The rows follow the
# paper's reflection logic, untuned (docs/modeling/cognition.md): safety up near a neighbour, reliability
# up on a degraded link or a handover, transit (Table I's α) otherwise.
EDGE_TABLE = {
    ("Critical", None, None): (0.1, 0.05, 0.85),  # safety dominant
    ("Warning", None, None): (0.2, 0.1, 0.7),  # the paper's example (prompt box)
    ("Safe", "Hand-over", None): (0.6, 0.25, 0.15),  # reliability up, taken from transit
    ("Safe", "Degraded", None): (0.6, 0.25, 0.15),
    ("Safe", "Stable", None): (0.77, 0.08, 0.15),  # Table I's α normalized
}


def table_weights(neighbour: str, link: str, target: str) -> np.ndarray:
    """The first row of :data:`EDGE_TABLE` that matches the descriptors, as an array (3,)."""
    for (n, lk, t), w in EDGE_TABLE.items():
        if n == neighbour and lk in (None, link) and t in (None, target):
            return np.asarray(w, dtype=float)
    raise ValueError(f"no rule for neighbour={neighbour!r}, link={link!r}, target={target!r}")


def _examples_line(prompt: str) -> str:
    """The first line of ``prompt`` that starts with ``[Historical Example``, "" when none."""
    start = 0 if prompt.startswith(_EXAMPLES_HEAD) else prompt.find(_EXAMPLES_LINE) + 1
    if start == 0 and not prompt.startswith(_EXAMPLES_HEAD):
        return ""
    end = prompt.find("\n", start)
    return prompt[start:] if end < 0 else prompt[start:end]


def _start_key(m):
    """The cache key of a prompt whose state line starts it (``m``: the match there, or None)."""
    return None if m is None else _KEY(m)


class RuleEdgeBackend(LLMBackend):
    """Rule-based stand-in for the edge LLM: the table weights of the prompt's three state
    descriptors, blended as ``(1 - β) w_table + β mean(w_examples)`` (β = ``example_blend``) with
    the few-shot examples whose (neighbour, link) equal the current ones, as ``[a, b, c]``
    (normalized, two decimals).

    The answer is a function of the ``[Current State]`` descriptors and the examples line only,
    so answers are cached by them (``cache_size`` entries, least recently used first out).
    """

    name = "rule"
    recorded_delays = False  # answers now, never with a recorded delay

    def __init__(self, example_blend: float = 0.5, model: str = "rule-edge", cache_size: int = 65536):
        if not 0.0 <= example_blend <= 1.0:
            raise ValueError(f"rule_example_blend must be in [0, 1], got {example_blend}")
        self.blend, self.model = float(example_blend), model
        # (target, neighbour or None, link, examples line) -> one shared (frozen) Completion
        self._answer_to = lru_cache(maxsize=int(cache_size))(self._completion)

    def _completion(self, key: tuple) -> Completion:
        target, neighbour, link, examples = key
        if target is None:
            return Completion(UNREADABLE)
        neighbour = neighbour or "Safe"  # no neighbour within sensing range
        w = tuple(float(x) for x in table_weights(neighbour, link, target))
        head = f"When Neighbor was {neighbour} and Link was {link}, optimal weights were ("
        if self.blend > 0.0 and head in examples:
            n, acc = 0, [0.0, 0.0, 0.0]
            for part in examples.split(head)[1:]:  # each matching example's "a, b, c)"
                acc = [a + float(v) for a, v in zip(acc, part[: part.index(")")].split(","))]
                n += 1
            w = tuple((1.0 - self.blend) * x + self.blend * a / n for x, a in zip(w, acc))
        total = w[0] + w[1] + w[2]
        return Completion(format_weights([round(x / total, 2) for x in w], brackets="[]"))

    @staticmethod
    def _key(prompt: str, m) -> tuple:
        """The cache key of ``prompt`` whose state line matched ``m`` (None: Nones, unreadable): its
        descriptors and its examples line, the first line starting with ``[Historical Example``."""
        if m is None:
            return None, None, None, None
        key = _KEY(m)
        start = m.start()
        if key[3] is None or (start and (prompt.startswith(_EXAMPLES_HEAD)
                                         or prompt.find(_EXAMPLES_LINE, 0, start) >= 0)):
            key = (*key[:3], _examples_line(prompt))  # not the line after the state, or not the first one
        return key

    def answer(self, prompt: str) -> str:
        return self._answer_to(self._key(prompt, _STATE.search(prompt))).text

    def complete(self, request: Request) -> Completion:
        return self._answer_to(self._key(request.prompt, _STATE.search(request.prompt)))

    def complete_batch(self, requests) -> list[Completion]:
        """:meth:`complete` of every request; equal answers share one (immutable) ``Completion``.
        Prompts that share a role line holding neither the state nor the examples line are read
        from their bodies (the same two lines)."""
        prompts = requests.prompts if isinstance(requests, RequestBatch) else [r.prompt for r in requests]
        if isinstance(prompts, PrefixedTexts) and prompts.prefix.endswith("\n") and not any(
                head in prompts.prefix for head in (_STATE_HEAD, _EXAMPLES_HEAD)):
            prompts = prompts.bodies
        # the usual layout, a state line first and the examples line next: the per-call work in C
        # (match, groups, cache), each match freed at once (a tick's thousand would wake the GC)
        keys = list(map(_start_key, map(_STATE.match, prompts)))
        for j in [j for j, k in enumerate(keys) if k is None or k[3] is None]:  # any other layout
            keys[j] = self._key(prompts[j], _STATE.search(prompts[j]))
        return list(map(self._answer_to, keys))


class RuleHapsBackend(LLMBackend):
    """Rule-based stand-in for the HAPS meta-controller LLM (rules: docs/modeling/cognition.md)."""

    name = "rule"

    RULES = ("near_quota", "breach", "offload")

    def __init__(self, near_quota_fraction: float = 0.8, model: str = "rule-haps", rule: str = "near_quota"):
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
            lines.append(f"Z{k}: {directive}")
        return "\n".join(lines)

    @staticmethod
    def _breach(loads: dict, zones: list, recall: bool = True) -> str:
        """The ``breach`` rule: directives only where a quota is exceeded; without ``recall`` the
        ``offload`` rule (never Recall)."""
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
