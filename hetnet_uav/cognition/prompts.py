"""Prompt templates of the two tiers (paper Sec. IV-D, the prompt box).

Edge prompts follow the modular template ``[Role] [Current State] [Historical Examples]
[Task]``, one section per line. With exactly one retrieved example the heading is the
singular ``[Historical Example]`` as in the paper's box; ``[Historical Examples]`` otherwise.
Weights print with at most two decimals and at least one (``0.2``, ``0.35``, ``1.0``).

The HAPS prompt uses the same four-part layout with the global meta-observation and asks
for one directive per zone, one line each: ``Z<k>: <Offload|Recall|Idle>``.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Sequence

import numpy as np

from .semantics import LINK_STATES, NEIGHBOUR_ZONES, TARGET_STATES

EDGE_ROLE = (
    "[Role]: You are an autonomous UAV edge-agent navigating a 3D corridor. Your task is to "
    "dynamically tune the multi-objective DRL reward weights (α1, α2, α3) for Transit Efficiency, "
    "Network Reliability, and Safety."
)
EDGE_TASK = (
    "[Task]: Based on the current state, output the updated scalarization weights in the exact "
    "format [w1, w2, w3]. Do not output conversational text or explanations."
)
EDGE_ROLE_LINE = EDGE_ROLE + "\n"  # what every edge prompt starts with (its body follows)
NO_EXAMPLES = "[Historical Examples]: None yet."
# what each weight buys, in the words of the paper's example rationale
OBJECTIVE_PHRASES = ("forward transit", "network reliability", "collision avoidance")

_PLAIN = re.compile(r"[\x20-\x21\x23-\x5b\x5d-\x7e\n]*\Z")  # printable ASCII but '"' and '\\', and newlines


def is_plain(text: str) -> bool:
    """``text`` is printable ASCII other than ``"`` and ``\\``, and newlines: its JSON string is
    itself with each newline written ``\\n`` (how the transcript writes the prompt bodies that
    :class:`..edge_agent.EdgeTick` vouches for, without escaping)."""
    return _PLAIN.match(text) is not None


DIRECTIVES = ("Idle", "Offload", "Recall")  # codes of env.apply_haps_directive: 0, 1, 2


def format_weight(x: float) -> str:
    """``0.2`` -> "0.2", ``0.35`` -> "0.35", ``1`` -> "1.0" (two decimals at most)."""
    s = f"{float(x):.2f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def format_weights(w: Sequence[float], brackets: str = "()") -> str:
    """``(0.2, 0.1, 0.7)`` or, with ``brackets="[]"``, ``[0.2, 0.1, 0.7]``."""
    return brackets[0] + ", ".join(format_weight(x) for x in w) + brackets[1]


def edge_current_state(
    target_code: int,
    neighbour_id: int,
    neighbour_code: int,
    neighbour_dist_m: float,
    node_name: str,
    link_code: int,
) -> str:
    """The ``[Current State]`` line from L(o_t^m) of one UAV."""
    parts = [f"Distance to target is {TARGET_STATES[target_code]}."]
    if neighbour_id < 0:
        parts.append("No neighbor UAV is within sensing range (Safe zone).")
    else:
        parts.append(
            f"Neighbor UAV-{neighbour_id} is in the {NEIGHBOUR_ZONES[neighbour_code]} zone "
            f"({neighbour_dist_m:.1f}m)."
        )
    parts.append(f"Network link to {node_name} is {LINK_STATES[link_code]}.")
    return "[Current State]: " + " ".join(parts)


def rationale(weights: Sequence[float]) -> str:
    """Why a weight vector is what it is: the top objective over the runner-up."""
    order = np.argsort(-np.asarray(weights, dtype=float), kind="stable")
    top, second = int(order[0]), int(order[1])
    adverb = "heavily " if float(weights[top]) >= 0.5 else ""
    return f"to {adverb}prioritize {OBJECTIVE_PHRASES[top]} over {OBJECTIVE_PHRASES[second]}"


def edge_example(neighbour_code: int, link_code: int, weights: Sequence[float]) -> str:
    """One few-shot example sentence (paper's box wording). Weights are rounded to the two
    printed decimals first, so the rationale matches the numbers shown."""
    w = np.round(np.asarray(weights, dtype=float), 2)
    return _edge_example(int(neighbour_code), int(link_code), float(w[0]), float(w[1]), float(w[2]))


@lru_cache(maxsize=4096)
def _edge_example(neighbour_code: int, link_code: int, w1: float, w2: float, w3: float) -> str:
    w = (w1, w2, w3)
    return (
        f"When Neighbor was {NEIGHBOUR_ZONES[neighbour_code]} and Link was {LINK_STATES[link_code]}, "
        f"optimal weights were {format_weights(w)} {rationale(w)}."
    )


def edge_examples_section(examples: Sequence[str]) -> str:
    if not examples:
        return NO_EXAMPLES
    head = "[Historical Example]: " if len(examples) == 1 else "[Historical Examples]: "
    return head + " ".join(examples)


def build_edge_prompt(current_state: str, examples: Sequence[str]) -> str:
    """The full edge prompt p_t^dyn: four lines, Role / Current State / Examples / Task."""
    return "\n".join((EDGE_ROLE, current_state, edge_examples_section(examples), EDGE_TASK))


# ----------------------------------------------------------------------------------- HAPS

HAPS_ROLE = (
    "[Role]: You are the HAPS meta-controller of an integrated terrestrial and non-terrestrial "
    "network (ITNTN). You balance the load of the TBSs and the HAPS so that no node exceeds its "
    "user quota Q_c while the aggregate throughput stays high."
)


def haps_task(num_zones: int) -> str:
    zones = "Z1" if num_zones == 1 else f"Z1 to Z{num_zones}"
    return (
        "[Task]: For each zone choose one directive: Offload (move the zone's UAVs off their congested "
        "node), Recall (bring the zone's UAVs back from the HAPS to terrestrial nodes), or Idle (no "
        f"change). Output exactly one line per zone, {zones}, in the format Z<k>: <Offload|Recall|Idle>. "
        "Do not output anything else."
    )


def build_haps_prompt(
    node_names: Sequence[str],
    load: Sequence[float],
    quota: Sequence[float],
    backhaul_used_bps: float,
    backhaul_cap_bps: float,
    uavs_per_zone: Sequence[int],
    zone_node: Sequence[int] | None = None,
) -> str:
    """The HAPS prompt from the meta-observation o_T^HAPS.

    :param node_names: (N,) names, HAPS last
    :param load: (N,) associated UAVs per node n_c
    :param quota: (N,) Q_c
    :param backhaul_used_bps: HAPS backhaul in use [bit/s]; ``backhaul_cap_bps`` C_max^HAPS
    :param uavs_per_zone: (Z,) UAV count per zone
    :param zone_node: (Z,) home TBS of each zone, the node Recall returns UAVs to (-1: none)
    """
    loads = ", ".join(f"{n} {round(float(c))}/{round(float(q))}" for n, c, q in zip(node_names, load, quota))
    zones = []
    for z, count in enumerate(uavs_per_zone):
        home = "no TBS"
        if zone_node is not None and 0 <= int(zone_node[z]) < len(node_names):
            home = f"home {node_names[int(zone_node[z])]}"
        zones.append(f"Z{z + 1} ({home}) {int(count)}")
    state = (
        f"[Current State]: Node loads (associated UAVs / quota): {loads}. HAPS backhaul in use: "
        f"{backhaul_used_bps / 1e6:.1f} of {backhaul_cap_bps / 1e6:.1f} Mbps. "
        f"UAVs per zone: {', '.join(zones)}."
    )
    return "\n".join((HAPS_ROLE, state, haps_task(len(uavs_per_zone))))
