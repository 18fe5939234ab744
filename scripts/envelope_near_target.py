"""What a trained Envelope (or DDQN) policy does near its target, and how optimistic the
envelope target is there (docs/modeling/learn.md, *Envelope: the homotopy*).

    python scripts/envelope_near_target.py <run_dir> [eval_seed] [steps]

Rolls the greedy policy of ``<run_dir>/model.zip`` out for ``steps`` control steps and
prints, per band of distance to the target [m]: the median speed [m/s], the greedy motion
primitive's shares, how often the shield changed it, and (Envelope) how often
``max over w' of alpha . max_a Q(s, a, w')`` over one update's preferences (alpha and three
Dirichlet draws) is not at ``w' = alpha``, with the gap in scalarized Q units.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch as th
from omegaconf import OmegaConf

from hetnet_uav.experiment.runner import build_env
from hetnet_uav.learn.envelope import EnvelopeMORL
from hetnet_uav.learn.evaluate import unwrap_core
from hetnet_uav.learn.factory import load_learner

BANDS_M = [(0.0, 10.0), (10.0, 25.0), (25.0, 60.0), (60.0, np.inf)]


def envelope_gap(model, obs: th.Tensor, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``(gap (M,), other_picked (M,) bool)`` of the envelope max over alpha and 3 random w'."""
    alpha = th.as_tensor(model.policy.eval_weights, dtype=th.float32)
    prefs = np.vstack([model.policy.eval_weights, rng.dirichlet(np.ones(alpha.numel()), 3)]).astype(np.float32)
    best = []
    for w in prefs:
        q = model.policy.q_net(obs, th.as_tensor(w).expand(obs.shape[0], -1))  # (M, A, K)
        best.append(th.einsum("bak,k->ba", q, alpha).max(dim=1).values)
    best = th.stack(best, 1)
    return (best.max(1).values - best[:, 0]).numpy(), (best.argmax(1) != 0).numpy()


def main(run_dir: str, seed: int = 1000, steps: int = 1200) -> None:
    run = Path(run_dir)
    cfg = OmegaConf.load(run / "run_config.yaml")
    env = build_env(cfg, run)
    model = load_learner(cfg, run / "model.zip")
    core = unwrap_core(env)
    n_nodes = int(core.network.num_nodes)
    n_prim = int(core.n_actions) // n_nodes
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=seed)
    rows = []  # distance, speed, greedy primitive, applied primitive, gap, other picked
    for _ in range(steps):
        dist = np.linalg.norm(np.asarray(core.swarm.target_m) - np.asarray(core.swarm.pos_m), axis=1)
        speed = np.linalg.norm(np.asarray(core.swarm.vel_mps), axis=1)
        o = th.as_tensor(obs, dtype=th.float32)
        with th.no_grad():
            if isinstance(model, EnvelopeMORL):
                w = th.as_tensor(model.policy.eval_weights, dtype=th.float32).expand(o.shape[0], -1)
                greedy = model.policy.greedy_actions(o, w).numpy()
                gap, other = envelope_gap(model, o, rng)
            else:
                greedy = model.q_net(o).argmax(dim=1).numpy()
                gap, other = np.full(len(dist), np.nan), np.zeros(len(dist), bool)
        act = np.asarray(model.predict(obs, deterministic=True)[0])
        rows.append(np.column_stack([dist, speed, greedy // n_nodes, act // n_nodes, gap, other]))
        obs, _, _, _, _ = env.step(act)
    r = np.vstack(rows)
    names = ["hover", "+x", "-x", "+y", "-y", "+z", "-z"] + [f"p{i}" for i in range(7, n_prim)]
    for lo, hi in BANDS_M:
        b = r[(r[:, 0] >= lo) & (r[:, 0] < hi)]
        if not len(b):
            continue
        share = np.bincount(b[:, 2].astype(int), minlength=n_prim) / len(b)
        print(f"d in [{lo:g}, {hi:g}) m: {len(b)} UAV-steps, median speed {np.median(b[:, 1]):.2f} m/s; greedy "
              + " ".join(f"{n} {s:.2f}" for n, s in zip(names, share))
              + f"; shield changed {np.mean(b[:, 2] != b[:, 3]):.2f}"
              + (f"; other w' picked {np.mean(b[:, 5]):.2f}, gap median {np.nanmedian(b[:, 4]):.3f}"
                 f" p90 {np.nanquantile(b[:, 4], 0.9):.3f}" if not np.isnan(b[:, 4]).all() else ""))


if __name__ == "__main__":
    main(sys.argv[1], *(int(a) for a in sys.argv[2:4]))
