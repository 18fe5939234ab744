"""The HAPS meta-controller (paper Sec. IV-A): every T_HAPS it turns the global
meta-observation o_T^HAPS into a prompt and the answer into one directive per zone
(0 Idle, 1 Offload, 2 Recall), applied through ``env.apply_haps_directive``. A failed
answer falls back to Idle for every zone (counted)."""

from __future__ import annotations

import numpy as np

from .parsing import ParsedDirectives, parse_directives
from .prompts import build_haps_prompt


class HapsController:
    """Prompt building and strict parsing for the HAPS tier.

    :param num_zones: Z, the zones the environment issues directives for
    """

    def __init__(self, num_zones: int):
        if num_zones < 1:
            raise ValueError(f"num_zones must be >= 1, got {num_zones}")
        self.num_zones = int(num_zones)

    def prompt(self, meta: dict) -> str:
        """The HAPS prompt from ``env.meta_observation()``."""
        counts = np.asarray(meta["uavs_per_zone"])
        if counts.shape[0] != self.num_zones:
            raise ValueError(f"meta_observation has {counts.shape[0]} zones, expected {self.num_zones}")
        return build_haps_prompt(
            meta["node_names"],
            meta["load"],
            meta["quota"],
            meta["haps_backhaul_bps"],
            meta["haps_capacity_bps"],
            counts,
            meta.get("zone_tbs"),
        )

    def parse(self, answer) -> ParsedDirectives:
        return parse_directives(answer, self.num_zones)

    def fallback(self) -> np.ndarray:
        """All zones Idle."""
        return np.zeros(self.num_zones, dtype=np.int64)
