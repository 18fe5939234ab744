"""The job list of a Hydra sweep, computed the way Hydra's basic sweeper computes it.

Used by the tests (does ``+exp=fig3d`` expand to methods x M x seeds?) and by
:mod:`hetnet_uav.analysis.loading` (which jobs of a multirun never produced a directory?).
"""

from __future__ import annotations

from typing import List, Mapping, Sequence


def expected_jobs(sweeper_params: Mapping[str, str] | None, arguments: Sequence[str] = ()) -> List[List[str]]:
    """Jobs of a sweep: the cartesian product of ``hydra.sweeper.params`` and ``arguments``.

    Args:
        sweeper_params: ``hydra.sweeper.params`` (key -> comma-separated values), or None.
        arguments: the command-line overrides (``hydra.overrides.task``); as in Hydra, a
            key given here replaces the same key of ``sweeper_params``.

    Returns:
        One list of ``key=value`` override strings per job, in Hydra's launch order.
    """
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    lines = [f"{k}={v}" for k, v in dict(sweeper_params or {}).items()] + [str(a) for a in arguments]
    overrides = OverridesParser.create().parse_overrides(lines)
    return [list(job) for job in BasicSweeper.split_arguments(overrides, None)[0]]


def sweep_jobs(overrides: Sequence[str] = ()) -> List[List[str]]:
    """Jobs that ``uav-hier train -m <overrides>`` launches (composes the config to read the sweep).

    Example: ``len(sweep_jobs(["+exp=fig3d"])) == 3 * 6 * 3``.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    from hetnet_uav.config import compose

    parsed = OverridesParser.create().parse_overrides([str(o) for o in overrides])
    fixed = [o.input_line for o in parsed if not o.is_sweep_override()]  # compose needs one value
    cfg = compose(fixed, return_hydra_config=True, validate=False)
    params = cfg.hydra.sweeper.get("params")
    params = OmegaConf.to_container(params) if params is not None else {}
    return expected_jobs(params, list(overrides))
