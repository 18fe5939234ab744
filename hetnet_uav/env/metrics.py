"""Per-slot running sums of the current flight and the finished UAV-episode rows (docs/outputs.md)."""

from __future__ import annotations

import numpy as np

from .reward import CRASH_CAUSES

EPISODE_KEYS = (
    "uav", "sim_time_s", "transport_reward", "survival_steps", "comm_reward", "ho_prob", "handovers",
    "collision", "crash_cause", "truncated", "reached_target", "mean_rate_mbps", "final_dist_m",
    "scalar_return", "alpha_1", "alpha_2", "alpha_3", "over_quota_frac",
)


def crash_cause_codes(causes: dict[str, np.ndarray], num_uavs: int) -> np.ndarray:
    """First cause that fired per UAV as an int code: 0 = none, i + 1 = ``CRASH_CAUSES[i]``.

    Separation comes first: a UAV that violates d_safe while also hitting the ground is a collision.
    """
    code = np.zeros(num_uavs, dtype=np.int64)
    for i in range(len(CRASH_CAUSES) - 1, -1, -1):
        flag = causes.get(CRASH_CAUSES[i])
        if flag is not None:
            code[np.asarray(flag, dtype=bool)] = i + 1
    return code


class EpisodeAccumulator:
    """Accumulates every slot's flight; vectorized update, dicts only for flights that end.

    :param num_uavs: M slots.
    """

    def __init__(self, num_uavs: int):
        self.num_uavs = int(num_uavs)
        m = self.num_uavs
        self.steps = np.zeros(m, dtype=np.int64)
        self.transport = np.zeros(m)
        self.wr_sum = np.zeros(m)
        self.rate_sum_mbps = np.zeros(m)
        self.handovers = np.zeros(m, dtype=np.int64)
        self.scalar_return = np.zeros(m)
        self.alpha_sum = np.zeros((m, 3))
        self.reached = np.zeros(m, dtype=bool)
        self.over_quota = np.zeros(m, dtype=np.int64)

    def reset(self, idx=None) -> None:
        """Clear the sums of slots ``idx`` (all if None)."""
        sel = slice(None) if idx is None else np.asarray(idx, dtype=np.int64)
        for arr in (self.steps, self.transport, self.wr_sum, self.rate_sum_mbps, self.handovers,
                    self.scalar_return, self.alpha_sum, self.reached, self.over_quota):
            arr[sel] = 0

    def update(self, r_tran, wr_mbps, rate_bps, handover, scalar_reward, alpha, reached, over_quota=None) -> None:
        """Add one control step of every slot. All arrays (M,), alpha (M, 3); ``over_quota`` (M,)
        bool: the UAV's serving node holds more than its quota Q_c this step (None: no)."""
        self.steps += 1
        self.transport += r_tran
        self.wr_sum += wr_mbps
        self.rate_sum_mbps += np.asarray(rate_bps) / 1e6
        self.handovers += np.asarray(handover, dtype=np.int64)
        self.scalar_return += scalar_reward
        self.alpha_sum += alpha
        self.reached |= np.asarray(reached, dtype=bool)
        if over_quota is not None:
            self.over_quota += np.asarray(over_quota, dtype=np.int64)

    def finish(self, idx: np.ndarray, cause_code: np.ndarray, truncated: np.ndarray,
               final_dist_m: np.ndarray, sim_time_s: float) -> list[dict]:
        """Rows of the flights of slots ``idx`` that end now (call before :meth:`reset`).

        :param cause_code: (M,) from :func:`crash_cause_codes`; truncated (M,) bool;
            final_dist_m (M,) distance to target at the end [m].
        """
        rows = []
        for i in np.asarray(idx, dtype=np.int64).tolist():
            n = max(int(self.steps[i]), 1)
            code = int(cause_code[i])
            a = self.alpha_sum[i] / n
            rows.append({
                "uav": i,
                "sim_time_s": float(sim_time_s),
                "transport_reward": float(self.transport[i]),
                "survival_steps": int(self.steps[i]),
                "comm_reward": float(self.wr_sum[i] / n),
                "ho_prob": float(self.handovers[i] / n),
                "handovers": int(self.handovers[i]),
                "collision": int(code == 1),
                "crash_cause": "none" if code == 0 else CRASH_CAUSES[code - 1],
                "truncated": int(bool(truncated[i]) and code == 0),
                "reached_target": int(self.reached[i]),
                "mean_rate_mbps": float(self.rate_sum_mbps[i] / n),
                "final_dist_m": float(final_dist_m[i]),
                "scalar_return": float(self.scalar_return[i]),
                "alpha_1": float(a[0]),
                "alpha_2": float(a[1]),
                "alpha_3": float(a[2]),
                "over_quota_frac": float(self.over_quota[i] / n),
            })
        return rows
