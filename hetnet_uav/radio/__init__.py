"""The ITNTN radio and network model: TBSs + HAPS, channel, SINR, rates, association.

Independent of the simulator and of learning: :class:`~hetnet_uav.radio.network.ITNTN`
takes UAV positions ``(M, 3)`` and association requests ``(M,)`` and returns a
:class:`~hetnet_uav.radio.network.LinkState`. Arrays over UAV x node are ``(M, N)`` with
``N = B + 1``; the HAPS is the last node (index ``B``).
"""

from .network import ITNTN, LinkState, RadioCounters
from .nodes import NodeSet, build_nodes, tbs_positions_m

__all__ = ["ITNTN", "LinkState", "RadioCounters", "NodeSet", "build_nodes", "tbs_positions_m"]
