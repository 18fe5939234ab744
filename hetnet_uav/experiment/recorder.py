"""CSV writers of a run directory: ``episodes.csv``, ``eval.csv``, ``steps.csv`` (docs/outputs.md).

Every row is flushed as it is written, so a crashed or interrupted run keeps what it
produced; :meth:`CsvTable.truncate_rows` cuts a file back to a checkpoint's row count
when a run resumes (no duplicated, no lost rows).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

#: Columns of episodes.csv and eval.csv, in order (docs/outputs.md is the reference).
EPISODE_COLUMNS: tuple[str, ...] = (
    "run_id", "method", "seed", "num_uavs", "num_tbs", "phase", "episode", "global_step", "sim_time_s", "uav",
    "transport_reward", "survival_steps", "comm_reward", "ho_prob", "handovers", "collision", "crash_cause",
    "truncated", "reached_target", "mean_rate_mbps", "final_dist_m", "scalar_return",
    "llm_calls", "llm_failures", "llm_mean_latency_s", "alpha_1", "alpha_2", "alpha_3",
)

#: Value written when an episode dict lacks a column (None = empty cell).
EPISODE_DEFAULTS: dict[str, Any] = {"llm_calls": 0, "llm_failures": 0, "llm_mean_latency_s": None}

#: Fixed columns of steps.csv; one ``load_<node>`` column per node follows ``overload``.
STEPS_COLUMNS_HEAD: tuple[str, ...] = (
    "run_id", "method", "seed", "global_step", "sim_time_s", "throughput_mbps", "mean_wr_mbps",
    "handover_rate", "haps_reward", "overload",
)
STEPS_COLUMNS_TAIL: tuple[str, ...] = ("mean_alpha_1", "mean_alpha_2", "mean_alpha_3", "episodes")


def node_column(name: str) -> str:
    """``TBS-1 -> load_tbs_1``, ``HAPS -> load_haps``."""
    return "load_" + "".join(c if c.isalnum() else "_" for c in str(name).lower())


def steps_columns(node_names: Sequence[str]) -> tuple[str, ...]:
    """All columns of steps.csv for a network with these node names (HAPS last)."""
    return STEPS_COLUMNS_HEAD + tuple(node_column(n) for n in node_names) + STEPS_COLUMNS_TAIL


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float) and math.isnan(value):
        return ""
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:  # numpy scalar
        return _cell(value.item())
    return value


class CsvTable:
    """One CSV file with a fixed header, appended to and flushed row by row.

    :param path: file path; created with its header if absent or empty.
    :param columns: column names in order.
    :param defaults: value for a column a row does not give (None = empty cell).
    :param keep_rows: on resume, the number of data rows to keep (the rest is cut off);
        None starts a fresh file.
    """

    def __init__(self, path: str | os.PathLike, columns: Sequence[str], defaults: Mapping[str, Any] | None = None,
                 keep_rows: int | None = None):
        self.path = Path(path)
        self.columns = tuple(columns)
        self.defaults = dict(defaults or {})
        if keep_rows is None or not self.path.exists():
            if keep_rows:
                raise FileNotFoundError(f"{self.path} is missing but the checkpoint counts {keep_rows} rows in it")
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(self.columns)
            self.rows = 0
        else:
            self.rows = self.truncate_rows(self.path, keep_rows, self.columns)
        self._file = open(self.path, "a", newline="")
        self._writer = csv.writer(self._file)

    @staticmethod
    def truncate_rows(path: Path, keep_rows: int, columns: Sequence[str]) -> int:
        """Cut ``path`` to its header plus the first ``keep_rows`` complete rows; return that count.

        Raises ``ValueError`` if the header differs from ``columns`` or the file has fewer rows.
        """
        with open(path, newline="") as f:
            lines = f.read().splitlines(keepends=True)
        if not lines or next(csv.reader([lines[0]])) != list(columns):
            raise ValueError(f"{path}: header does not match the schema of docs/outputs.md; cannot resume into it")
        kept = lines[: 1 + keep_rows]
        if len(kept) - 1 < keep_rows or (kept and not kept[-1].endswith("\n")):
            raise ValueError(f"{path} has {len(lines) - 1} rows, fewer than the checkpoint's {keep_rows}")
        tmp = path.with_suffix(path.suffix + ".tmp")
        with open(tmp, "w", newline="") as f:
            f.writelines(kept)
        os.replace(tmp, path)
        return keep_rows

    def write(self, row: Mapping[str, Any]) -> None:
        """Append one row (missing columns from ``defaults``, unknown keys ignored) and flush."""
        self._writer.writerow([_cell(row.get(c, self.defaults.get(c))) for c in self.columns])
        self._file.flush()
        self.rows += 1

    def write_many(self, rows: Iterable[Mapping[str, Any]]) -> None:
        for row in rows:
            self._writer.writerow([_cell(row.get(c, self.defaults.get(c))) for c in self.columns])
            self.rows += 1
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


class EpisodeRecorder:
    """episodes.csv / eval.csv: adds the run columns and the running episode index to env episode dicts.

    :param path: the CSV file.
    :param meta: constant columns ``run_id, method, seed, num_uavs, num_tbs, phase``.
    :param keep_rows: resume: rows to keep (= index of the next episode).
    """

    def __init__(self, path: str | os.PathLike, meta: Mapping[str, Any], keep_rows: int | None = None):
        self.table = CsvTable(path, EPISODE_COLUMNS, EPISODE_DEFAULTS, keep_rows)
        self.meta = dict(meta)

    @property
    def rows(self) -> int:
        return self.table.rows

    def add(self, episodes: Iterable[Mapping[str, Any]], global_step: int | None = None,
            sim_time_s: float | None = None, **extra: Any) -> list[dict]:
        """Write one row per finished UAV-episode dict; ``global_step`` / ``sim_time_s`` override the env's.

        :return: the rows written (with ``episode`` index).
        """
        out = []
        for ep in episodes:
            row = {**ep, **self.meta, **extra, "episode": self.table.rows + len(out)}
            if global_step is not None:
                row["global_step"] = int(global_step)
            if sim_time_s is not None:
                row["sim_time_s"] = float(sim_time_s)
            out.append(row)
        if out:
            self.table.write_many(out)
        return out

    def close(self) -> None:
        self.table.close()
