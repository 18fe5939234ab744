"""Which runs one figure may draw together, and the provenance line each artefact carries.

A figure compares methods along one swept axis. Its runs may differ in the swept keys and the
seed; runs of one method must agree in everything else (the radio regime, the budget, the
physics …); runs of different methods may differ only in what makes them a method
(:data:`PER_METHOD_PREFIXES`: its ``method.*``, ``learner.*``, per-method budget ``train.*``
and observation options). :func:`check_not_mixed` refuses anything else in one line, so a
Fig. 3c point can never silently come from another regime (issue 32).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

from .loading import AnalysisInputError, RunRecord, is_noise_key

#: Keys every sweep varies: the seed, and the figure's axis (added per figure).
SEED_KEYS = ("seed",)
AXIS_KEYS = {"num_uavs": "scenario.num_uavs", "num_tbs": "scenario.num_tbs"}
#: Config prefixes that may differ between methods (never between runs of one method).
PER_METHOD_PREFIXES = ("method.", "learner.", "train.", "env.observation.")


class MixedRunsError(AnalysisInputError):
    """A figure's runs differ in a setting that is neither swept nor the seed (one line)."""


def _values(runs: Sequence[RunRecord], key: str) -> Counter:
    return Counter(repr(r.config.get(key, "<absent>")) for r in runs)


def config_conflicts(runs: Sequence[RunRecord], swept: Iterable[str] = ()) -> List[Tuple[str, str, Counter]]:
    """``(scope, key, value counts)`` for every key that differs where it may not.

    ``scope`` is a method name (runs of that method differ in ``key``) or ``"methods"``
    (methods differ in a key outside :data:`PER_METHOD_PREFIXES`). Runs without a config
    (synthetic fixtures) are not compared.
    """
    allowed = set(SEED_KEYS) | set(swept)
    runs = [r for r in runs if r.config]
    if len(runs) < 2:
        return []
    keys = sorted({k for r in runs for k in r.config if k not in allowed and not is_noise_key(k)})
    conflicts: List[Tuple[str, str, Counter]] = []
    by_method: Dict[str, List[RunRecord]] = defaultdict(list)
    for r in runs:
        by_method[r.method].append(r)
    for method, group in sorted(by_method.items()):
        for k in keys:
            counts = _values(group, k)
            if len(counts) > 1:
                conflicts.append((method, k, counts))
    for k in keys:
        if k.startswith(PER_METHOD_PREFIXES):
            continue
        counts = _values(runs, k)
        if len(counts) > 1 and not any(c[1] == k for c in conflicts):
            conflicts.append(("methods", k, counts))
    return conflicts


def check_not_mixed(runs: Sequence[RunRecord], figure: str, swept: Iterable[str] = ()) -> None:
    """Raise :class:`MixedRunsError` when :func:`config_conflicts` finds any (the first named,
    with its values and run counts, and how many more)."""
    conflicts = config_conflicts(runs, swept)
    if not conflicts:
        return
    scope, key, counts = conflicts[0]
    values = ", ".join(f"{v} in {n} runs" for v, n in counts.most_common())
    who = f"runs of {scope}" if scope != "methods" else "the methods' runs"
    more = f" (and {len(conflicts) - 1} more differences)" if len(conflicts) > 1 else ""
    raise MixedRunsError(
        f"{figure}: refusing to mix runs: {who} differ in {key} ({values}){more}; "
        "draw each regime from its own runs"
    )


def regime_label(cross_tier: Optional[bool]) -> str:
    """Words for ``radio.cross_tier_interference``."""
    if cross_tier is None:
        return "radio regime not recorded"
    return (
        "shared carrier (cross-tier TBS-HAPS interference on)"
        if cross_tier
        else "separate carriers (2.0 / 2.1 GHz, no cross-tier interference)"
    )


# --------------------------------------------------------------------------- provenance
def _short(commit: str) -> str:
    return commit[:10] + ("+dirty" if commit.endswith("+dirty") else "") if commit else "?"


def provenance(runs: Sequence[RunRecord], set_info: Optional[dict] = None) -> Dict[str, str]:
    """Commit, command, budget, seeds and dates of ``runs`` (from the runs' own records, never
    from the present): ``{"commit", "command", "budget", "seeds", "date"}``, each one text."""
    set_info = set_info or {}
    commits = sorted({str(r.provenance.get("commit", "")) for r in runs if r.provenance.get("commit")})
    commands = sorted(
        {str(r.provenance.get("set_command", "")) for r in runs if r.provenance.get("set_command")}
    )
    if not commands and set_info.get("command"):
        commands = [str(set_info["command"])]
    dates = sorted(str(r.provenance.get("finished", ""))[:10] for r in runs if r.provenance.get("finished"))
    budgets = Counter()
    for r in runs:
        if r.budget_uav_steps is not None:
            budgets[(r.method, int(r.budget_uav_steps), r.profile)] += 1
    per_budget: Dict[Tuple[int, str], List[str]] = defaultdict(list)
    for (method, b, p), _ in sorted(budgets.items()):
        per_budget[(b, p)].append(method)
    if len(per_budget) == 1:
        (b, p), _ = next(iter(per_budget.items()))
        budget = f"{b:,} UAV transitions per learned run ({p})"
    elif per_budget:
        budget = "; ".join(f"{', '.join(ms)}: {b:,} ({p})" for (b, p), ms in sorted(per_budget.items()))
    else:
        budget = "references only (no training)"
    seeds = sorted({r.seed for r in runs})
    return {
        "commit": ", ".join(_short(c) for c in commits) if commits else "not recorded",
        "command": " | ".join(commands) if commands else "not recorded",
        "budget": budget,
        "seeds": ", ".join(str(s) for s in seeds) + f" ({len(seeds)})",
        "date": (dates[0] if dates[0] == dates[-1] else f"{dates[0]} to {dates[-1]}")
        if dates
        else "not recorded",
    }


def provenance_lines(
    runs: Sequence[RunRecord], set_info: Optional[dict] = None, width: int = 150, budget: bool = True
) -> List[str]:
    """Footer lines: commit, date and seeds; the budget (``budget=False``: only when the methods'
    budgets differ, the figures' own budget note naming the rest); the command (wrapped at ``width``)."""
    import textwrap

    p = provenance(runs, set_info)
    per_method = ": " in p["budget"]  # "ddqn, hier_llm: 1,000,000 (quick); envelope: ..."
    return [
        f"commit {p['commit']}; runs finished {p['date']}; seeds {p['seeds']}",
        *([f"budget: {p['budget']}"] if budget or per_method else []),
        *textwrap.wrap(f"command: {p['command']}", width, subsequent_indent="    "),
    ]


def provenance_header(runs: Sequence[RunRecord], set_info: Optional[dict] = None) -> str:
    """The Markdown block at the top of a summary."""
    p = provenance(runs, set_info)
    return (
        "\n".join(
            [
                f"- commit: `{p['commit']}`",
                f"- command: `{p['command']}`",
                f"- budget: {p['budget']}",
                f"- seeds: {p['seeds']}",
                f"- runs finished: {p['date']}",
            ]
        )
        + "\n"
    )
