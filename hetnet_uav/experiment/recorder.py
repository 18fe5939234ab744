"""CSV writers of a run directory: ``episodes.csv``, ``eval.csv``, ``steps.csv`` (docs/outputs.md).

Every row is flushed as it is written, so a crashed or interrupted run keeps what it
produced; :meth:`CsvTable.truncate_rows` cuts a file back to a checkpoint's row count
when a run resumes (no duplicated, no lost rows). Before cutting, it checks the rows it
keeps: each has the header's number of fields, the ``episode`` ids run 0, 1, … (or the
``global_step`` column never decreases), and, when the checkpoint recorded them, the kept
bytes have the recorded length and SHA-256. A file changed after the checkpoint (a row
lost, a line edited or inserted) is refused with one line naming the first bad line.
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
    "llm_calls", "llm_failures", "llm_mean_latency_s", "alpha_1", "alpha_2", "alpha_3", "over_quota_frac",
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
                 keep_rows: int | None = None, id_column: str | None = None, monotone_column: str | None = None,
                 expect: Mapping[str, Any] | None = None):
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
            self.rows = self.truncate_rows(self.path, keep_rows, self.columns, id_column, monotone_column, expect)
        self._file = open(self.path, "a", newline="")
        self._writer = csv.writer(self._file)

    def size(self) -> int:
        """Bytes written so far (flushed)."""
        self._file.flush()
        return self._file.tell()

    @staticmethod
    def truncate_rows(path: Path, keep_rows: int, columns: Sequence[str], id_column: str | None = None,
                      monotone_column: str | None = None, expect: Mapping[str, Any] | None = None) -> int:
        """Cut ``path`` to its header plus the first ``keep_rows`` complete rows; return that count.

        ``id_column``: its values in the kept rows must be 0, 1, …; ``monotone_column``: must
        never decrease; ``expect``: ``{"bytes", "sha256"}`` of the kept part, as recorded at
        the checkpoint. Raises ``ValueError`` (one line) if the header differs from
        ``columns``, the file has fewer rows, or a kept row fails these checks.
        """
        kept = CsvTable.verify_rows(path, keep_rows, columns, id_column, monotone_column, expect)
        tmp = path.with_suffix(path.suffix + ".tmp")
        with open(tmp, "w", newline="") as f:
            f.writelines(kept)
        os.replace(tmp, path)
        return keep_rows

    @staticmethod
    def verify_rows(path: Path, keep_rows: int, columns: Sequence[str], id_column: str | None = None,
                    monotone_column: str | None = None, expect: Mapping[str, Any] | None = None) -> list[str]:
        """The checks of :meth:`truncate_rows` without cutting the file (a completed run's resume);
        returns the header and the first ``keep_rows`` lines. Raises ``ValueError`` (one line)."""
        with open(path, "rb") as f:
            raw = f.read()
        lines = raw.decode("utf-8", errors="replace").splitlines(keepends=True)
        if not lines or next(csv.reader([lines[0]])) != list(columns):
            raise ValueError(f"{path}: header does not match the schema of docs/outputs.md; cannot resume into it")
        kept = lines[: 1 + keep_rows]
        if len(kept) - 1 < keep_rows or (kept and not kept[-1].endswith("\n")):
            raise ValueError(f"{path} has {len(lines) - 1} rows, fewer than the checkpoint's {keep_rows}")
        _check_rows(path, kept, list(columns), id_column, monotone_column)
        if expect and expect.get("bytes") is not None:
            n = int(expect["bytes"])
            import hashlib

            if len(raw) < n or (expect.get("sha256") and hashlib.sha256(raw[:n]).hexdigest() != expect["sha256"]):
                raise ValueError(f"{path}: its first {keep_rows} rows differ from the ones the checkpoint recorded "
                                 "(the file was edited after the checkpoint); restore it, or start a new run")
        return kept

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


def _check_rows(path: Path, lines: list, columns: list, id_column: str | None, monotone_column: str | None) -> None:
    """The data rows of ``lines`` (header first) are well-formed: see :meth:`CsvTable.truncate_rows`."""
    width = len(columns)
    id_at = columns.index(id_column) if id_column in columns else None
    mono_at = columns.index(monotone_column) if monotone_column in columns else None
    last = None
    advice = "the file was changed after the checkpoint; restore it, or start a new run"
    for i, fields in enumerate(csv.reader(lines[1:])):
        line = i + 2
        if len(fields) != width:
            raise ValueError(f"{path} line {line} is not a row of this file ({len(fields)} fields, {width} expected); "
                             + advice)
        if id_at is not None:
            try:
                value = int(fields[id_at])
            except ValueError:
                value = fields[id_at]
            if value != i:
                raise ValueError(f"{path} line {line} has {id_column}={value!r} where the checkpoint expects {i} "
                                 f"(a row was lost, repeated or inserted); " + advice)
        if mono_at is not None:
            try:
                value = float(fields[mono_at])
            except ValueError:
                raise ValueError(f"{path} line {line}: {monotone_column}={fields[mono_at]!r} is not a number; "
                                 + advice) from None
            if last is not None and value < last:
                raise ValueError(f"{path} line {line}: {monotone_column} goes back from {last:g} to {value:g}; "
                                 + advice)
            last = value


class EpisodeRecorder:
    """episodes.csv / eval.csv: adds the run columns and the running episode index to env episode dicts.

    :param path: the CSV file.
    :param meta: constant columns ``run_id, method, seed, num_uavs, num_tbs, phase``.
    :param keep_rows: resume: rows to keep (= index of the next episode).
    """

    def __init__(self, path: str | os.PathLike, meta: Mapping[str, Any], keep_rows: int | None = None,
                 expect: Mapping[str, Any] | None = None):
        self.table = CsvTable(path, EPISODE_COLUMNS, EPISODE_DEFAULTS, keep_rows, id_column="episode",
                              monotone_column="global_step", expect=expect)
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
