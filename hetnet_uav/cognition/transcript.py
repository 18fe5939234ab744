"""``llm_transcript.jsonl``: one JSON object per LLM call, written and flushed when the
call's fate in the simulation is decided (applied, failed, dropped, discarded).

Fields: ``session`` (id of the wrapper that wrote it: train and eval append to one file),
``reset`` (env resets of that wrapper before the call), ``tier`` (edge | haps), ``caller``
(UAV slot id, -1 = HAPS), ``caller_name`` (``UAV-3`` / ``HAPS``), ``sim_time_s`` (request
time), ``request_step``, ``resolved_step`` (when its fate was decided), ``applied_step``
(null when not applied), ``prompt``, ``prompt_sha256``, ``answer`` (raw text, null on
error), ``error``, ``parsed`` (weights or directive names, null on failure), ``outcome``
(``ok`` | ``clipped`` | a parse-failure reason | ``error`` | ``late_dropped`` | ``discarded``
| ``unresolved``), ``failure`` (bool), ``wall_latency_s``, ``sim_latency_s``, ``backend``,
``model``, ``attempts``, and for the HAPS ``haps_reward`` at the request.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Iterator, Optional

TRANSCRIPT_NAME = "llm_transcript.jsonl"


def prompt_hash(prompt: str) -> str:
    """SHA-256 hex digest of the prompt text (UTF-8)."""
    return hashlib.sha256(prompt.encode("utf-8")).hexdigest()


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


class TranscriptWriter:
    """Appends records to a JSONL file, flushing after each. ``path=None`` keeps them in
    memory only (``records``)."""

    def __init__(self, path: Optional[str | Path], keep_in_memory: bool = False, fast: bool = False):
        """``fast=True``: the caller guarantees no NaN/inf floats (skips the clean-up pass)."""
        self.fast = bool(fast)
        self.path = Path(path) if path is not None else None
        self.keep = keep_in_memory or path is None
        self.records: list[dict] = []
        self.count = 0
        self._fh = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8")

    def write(self, record: dict, flush: bool = True) -> None:
        rec = record if self.fast else {k: _clean(v) for k, v in record.items()}
        if self._fh is not None:
            self._fh.write(json.dumps(rec, ensure_ascii=False) + "\n")
            if flush:
                self._fh.flush()
        if self.keep:
            self.records.append(rec)
        self.count += 1

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def read_transcript(path: str | Path) -> Iterator[dict]:
    """Records of a transcript file; a truncated last line (killed run) is skipped."""
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                yield json.loads(line)
            except json.JSONDecodeError:
                continue
