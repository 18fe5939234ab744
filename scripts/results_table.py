#!/usr/bin/env python
"""Print the README's results table (markdown) from results sets' ``figures/summary.csv``.

    python scripts/results_table.py results/issue31_quick [results/<other>=<row label suffix> ...]

One row per method and set: reached, flights with a collision, the paper's four metrics, mean ±
95 % CI half-width over seeds (`uav-hier figures` writes summary.csv).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

COLUMNS = (("reached_target", "{:.2f}"), ("collision", "{:.0%}"), ("transport_reward", "{:.0f}"),
           ("survival_steps", "{:.0f}"), ("comm_reward", "{:.1f}"), ("ho_prob", "{:.4f}"))
ORDER = ("hier_llm", "ddqn", "edge_only", "haps_only", "envelope", "scripted", "scripted_naive", "random",
         "hover_best_node")


def cell(row, name: str, fmt: str) -> str:
    mean, half = row[f"{name}_mean"], row.get(f"{name}_ci95")
    if pd.isna(half) or int(row["n_seeds"]) < 2:
        return fmt.format(mean)
    if fmt.endswith("%}"):
        return f"{mean:.0%} ± {half:.0%}"
    return f"{fmt.format(mean)} ± {fmt.format(half)}"


def main(args: list[str]) -> None:
    print("| method | seeds | reached | flights with a collision | transport Σ R_tran | survival [steps] "
          "| comm [Mbps] | HO [1/step] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for arg in args:
        path, _, label = arg.partition("=")
        table = pd.read_csv(Path(path) / "figures" / "summary.csv")
        table["order"] = [ORDER.index(m) if m in ORDER else 99 for m in table["method"]]
        for _, row in table.sort_values("order").iterrows():
            name = f"`{row['method']}`" + (f" {label}" if label else "")
            if bool(row["reference"]):
                name = f"*{name} (reference)*"
            cells = [cell(row, c, f) for c, f in COLUMNS]
            print(f"| {name} | {int(row['n_seeds'])} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
