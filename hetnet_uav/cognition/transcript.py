"""``llm_transcript.jsonl``: one JSON object per LLM call, written when the call's fate in
the simulation is decided (applied, failed, dropped, discarded) and flushed at the end of that
step; the records of a step that only discarded calls (flights that ended between ticks) are
flushed with the next step's, at most T_LLM later, or a checkpoint's
:meth:`TranscriptWriter.position`. The records and their encoding: :mod:`.records`.

Fields: ``session`` (id of the wrapper that wrote it: train and eval append to one file),
``reset`` (env resets of that wrapper before the call), ``tier`` (edge | haps), ``caller``
(UAV slot id, -1 = HAPS), ``caller_name`` (``UAV-3`` / ``HAPS``), ``sim_time_s`` (request
time), ``request_step``, ``resolved_step`` (when its fate was decided), ``applied_step``
(null when not applied), ``prompt``, ``prompt_sha256``, ``answer`` (raw text, null on
error), ``error``, ``parsed`` (weights or directive names, null on failure), ``outcome``
(``ok`` | ``clipped`` | a parse-failure reason | ``error`` | ``late_dropped`` | ``discarded``
| ``unresolved``), ``failure`` (bool), ``wall_latency_s``, ``sim_latency_s``, ``backend``,
``model``, ``attempts``, and for the HAPS ``haps_reward`` at the request.

Size (issue 14): a record is ~1.2 kB of JSON (M = 1000, rule tiers; the prompt ~0.7 kB of it),
and a run makes one per call, so an M = 1000 run writes tens of MB. The file is therefore
*rotated*: once the active ``llm_transcript.jsonl`` passes ``segment_bytes`` at a flush, it
becomes segment ``llm_transcript.<k>.jsonl`` (k = 00000, 00001, …), gzip-compressed to
``llm_transcript.<k>.jsonl.gz``, and a new active file starts. gzip's 32 kB window spans
~25 records, so the repeated ``[Role]``/``[Task]`` lines and keys compress away (~70 B per
call in the segments, measured); the active file stays below ``segment_bytes`` plus one
step's records. Every record is kept, in order: :func:`read_transcript` reads the segments,
then the active file. A transcript written before rotation (one plain file) reads the same.

With ``background=True`` (the wrapper) the compression of a rotated segment runs on a
helper thread (zlib releases the GIL), so the simulation does not wait for it; at most one
runs at a time, and :meth:`TranscriptWriter.close` waits for it. Until it is done the
plain segment is there and reads the same.

Writing many records at once (:meth:`TranscriptWriter.write_lines`): the caller encodes
them (:class:`.records.BatchEncoder`, byte for byte :func:`.records.json_line`) and one
``write`` takes them all.

Rotation never loses or duplicates a record if killed: the active file is first *renamed*
to the plain segment (atomic), then compressed to a temporary file that is renamed to the
``.gz`` name, and only then the plain segment is removed; a reader prefers the ``.gz`` of an
index and ignores a plain segment beside it.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import re
import threading
from pathlib import Path
from typing import Iterator, Optional, Sequence

from .records import json_line, prompt_hash  # noqa: F401 - prompt_hash: part of the transcript's API

TRANSCRIPT_NAME = "llm_transcript.jsonl"
#: default rotation size of the active file [bytes] (``cognition.transcript_segment_mb``)
SEGMENT_BYTES = 8 << 20
GZIP_LEVEL = 6  # level 9 saves ~2 % more at 2/3 of the speed (measured on a transcript)


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def segment_path(path: Path, index: int, compressed: bool = True) -> Path:
    """``llm_transcript.jsonl`` -> ``llm_transcript.00003.jsonl.gz`` (or the plain ``.jsonl``)."""
    stem, suffix = (path.name[: -len(".jsonl")], ".jsonl") if path.name.endswith(".jsonl") else (path.name, "")
    return path.with_name(f"{stem}.{index:05d}{suffix}" + (".gz" if compressed else ""))


def segment_files(path: str | Path) -> list[tuple[int, Path]]:
    """Every segment file of the transcript ``path`` (plain and ``.gz``) with its index."""
    path = Path(path)
    stem = path.name[: -len(".jsonl")] if path.name.endswith(".jsonl") else path.name
    suffix = ".jsonl" if path.name.endswith(".jsonl") else ""
    pattern = re.compile(re.escape(stem) + r"\.(\d{5,})" + re.escape(suffix) + r"(\.gz)?$")
    if not path.parent.is_dir():
        return []
    return sorted((int(m.group(1)), p) for p in path.parent.iterdir() if (m := pattern.match(p.name)))


def _segments_by_index(path: Path) -> dict[int, Path]:
    found: dict[int, Path] = {}
    for k, p in segment_files(path):
        if p.name.endswith(".gz") or k not in found:
            found[k] = p
    return dict(sorted(found.items()))


def segments(path: str | Path) -> list[Path]:
    """The rotated segments of the transcript ``path``, oldest first: for each index its ``.gz``,
    or the plain segment when a rotation was killed before its compression finished."""
    return list(_segments_by_index(Path(path)).values())


def _compress_segment(plain: Path) -> Path:
    """``x.jsonl`` -> ``x.jsonl.gz`` via a temporary file and a rename; the plain file is removed last."""
    gz = plain.with_name(plain.name + ".gz")
    tmp = gz.with_name(gz.name + f".tmp-{os.getpid()}")
    with open(plain, "rb") as src, open(tmp, "wb") as raw:
        with gzip.GzipFile(filename="", mode="wb", fileobj=raw, compresslevel=GZIP_LEVEL, mtime=0) as out:
            while chunk := src.read(1 << 20):
                out.write(chunk)
        raw.flush()
        os.fsync(raw.fileno())
    os.replace(tmp, gz)
    plain.unlink()
    return gz


# Chunks joined per write in ``write_lines``: ~50 lines, ~60 kB, below glibc's 128 kB mmap threshold,
# so each piece reuses freed heap memory. One join of a tick's ~1 MB took a fresh mapping each time:
# ~256 page faults, 1.0-1.2 ms at M = 1000 against 0.1 ms for the same join in warm memory.
_WRITE_CHUNKS = 350
# The file's buffer [bytes]: the pieces are copied into it and reach the kernel in ~1 MB writes
# (a system call per ~60 kB piece cost 0.85 ms per tick's MB here, one per MB 0.55 ms).
_BUFFER_BYTES = 1 << 20


class TranscriptWriter:
    """Appends records to a JSONL file, flushing after each; rotates it into gzip segments
    (module doc). ``path=None`` keeps them in memory only (``records``).

    :param segment_bytes: rotate the active file once a flush finds it at least this long
        [bytes]; 0 or None never rotates (one plain file, as before rotation existed).
    """

    def __init__(self, path: Optional[str | Path], keep_in_memory: bool = False, fast: bool = False,
                 segment_bytes: Optional[int] = SEGMENT_BYTES, background: bool = False):
        """``fast=True``: the caller guarantees no NaN/inf floats (skips the clean-up pass);
        ``background=True``: rotated segments are compressed on a helper thread (module doc)."""
        self.fast = bool(fast)
        self.background = bool(background)
        self._compressing: Optional[threading.Thread] = None
        self._compress_error: Optional[BaseException] = None
        self.path = Path(path) if path is not None else None
        self.keep = keep_in_memory or path is None
        self.segment_bytes = int(segment_bytes or 0)
        self.records: list[dict] = []
        self.count = 0
        self._fh = None
        self._bytes = 0  # length of the active file [bytes]
        self._segments = 0  # rotated segments before the active file
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "ab", buffering=_BUFFER_BYTES)
            self._bytes = self._fh.tell()
            done = _segments_by_index(self.path)
            for plain in (q for q in done.values() if not q.name.endswith(".gz")):
                _compress_segment(plain)  # a rotation killed before its compression finished
            self._segments = max(done) + 1 if done else 0

    @property
    def has_file(self) -> bool:
        """Records go to a file (else only to ``records``)."""
        return self._fh is not None

    def write(self, record: dict, flush: bool = True) -> None:
        rec = record if self.fast else {k: _clean(v) for k, v in record.items()}
        if self._fh is not None:
            line = json_line(rec).encode("utf-8")
            self._fh.write(line)
            self._bytes += len(line)
            if flush:
                self.flush()
        if self.keep:
            self.records.append(rec)
        self.count += 1

    def write_lines(self, lines: Sequence[bytes], count: int) -> None:
        """Append ``count`` encoded records at once, not flushed: ``lines`` are chunks whose
        concatenation is each record's :func:`.records.json_line` as UTF-8, newline included. For a
        writer with a file that keeps no records in memory; no clean-up pass (as ``fast``)."""
        if self.keep:
            raise ValueError("write_lines is for a writer with a file that keeps no records in memory")
        self._append(lines)
        self.count += int(count)

    def _append(self, lines: Sequence[bytes]) -> None:
        """The chunks ``lines`` to the active file (not flushed)."""
        if self._fh is not None:
            step = _WRITE_CHUNKS
            if len(lines) <= step:
                data = b"".join(lines)
                self._fh.write(data)
                self._bytes += len(data)
            else:  # a tick's ~1 MB in pieces that fit the heap's reused memory (see _WRITE_CHUNKS)
                write, total = self._fh.write, 0
                for k in range(0, len(lines), step):
                    total += write(b"".join(lines[k:k + step]))
                self._bytes += total

    def flush(self) -> None:
        """Flush, and rotate the active file when it has reached ``segment_bytes`` (whole records only)."""
        if self._fh is None:
            return
        self._fh.flush()
        if self.segment_bytes and self._bytes >= self.segment_bytes:
            self.rotate()

    def rotate(self) -> Optional[Path]:
        """Close the active file as the next segment, compress it, and start an empty active file."""
        if self._fh is None or self._bytes == 0:
            return None
        self._fh.close()
        plain = segment_path(self.path, self._segments, compressed=False)
        self.wait_compression()  # one compression at a time
        os.replace(self.path, plain)  # from here on every record is in a segment
        self._fh = open(self.path, "ab", buffering=_BUFFER_BYTES)
        self._bytes = 0
        self._segments += 1
        if not self.background:
            return _compress_segment(plain)
        self._compressing = threading.Thread(
            target=self._compress_quietly, args=(plain,), name="hetnet-transcript-gzip", daemon=True
        )
        self._compressing.start()
        return plain.with_name(plain.name + ".gz")

    def _compress_quietly(self, plain: Path) -> None:
        try:
            _compress_segment(plain)
        except BaseException as exc:  # noqa: BLE001 - reported by wait_compression
            self._compress_error = exc

    def wait_compression(self) -> None:
        """Wait for a background compression; re-raise its error (the plain segment stays)."""
        if self._compressing is not None:
            self._compressing.join()
            self._compressing = None
        if self._compress_error is not None:
            exc, self._compress_error = self._compress_error, None
            raise exc

    def position(self) -> dict:
        """Where the transcript stands (what a checkpoint records): ``segments`` rotated so far
        and the active file's ``bytes``."""
        self.flush()
        return {"bytes": int(self._bytes), "segments": int(self._segments)}

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        self.wait_compression()


def rollback_transcript(path: str | Path, position: Optional[dict]) -> None:
    """Cut the transcript back to a checkpoint's :meth:`TranscriptWriter.position` (resume).

    Records written after it are dropped. When the active file of that moment has since been
    rotated, segment ``segments`` holds it (plus later records): its first ``bytes`` become
    the active file again and the later segments go. Re-running it gives the same result
    (a resume killed half-way repeats it). A position without ``segments`` (older
    checkpoints) means 0.
    """
    path = Path(path)
    if not position or position.get("bytes") is None:
        return
    keep_bytes, keep_segments = int(position["bytes"]), int(position.get("segments", 0) or 0)
    later = [p for k, p in _segments_by_index(path).items() if k >= keep_segments]
    if later:
        first = later[0]
        opener = gzip.open if first.name.endswith(".gz") else open
        with opener(first, "rb") as fh:
            head = fh.read(keep_bytes)
        tmp = path.with_name(path.name + f".tmp-{os.getpid()}")
        tmp.write_bytes(head)
        os.replace(tmp, path)
        for k, p in segment_files(path):  # plain leftovers beside a .gz too
            if k >= keep_segments:
                p.unlink()
    elif path.is_file() and path.stat().st_size > keep_bytes:
        os.truncate(path, keep_bytes)


def _open_segment(f: Path):
    """Open a transcript file for reading text. A plain segment that is gone was compressed
    meanwhile by the writer's gzip thread (its ``.gz`` is renamed in before the plain file is
    removed), so its ``.gz`` is read instead."""
    if f.name.endswith(".gz"):
        return gzip.open(f, "rt", encoding="utf-8")
    try:
        return open(f, "rt", encoding="utf-8")
    except FileNotFoundError:
        gz = f.with_name(f.name + ".gz")
        if not gz.is_file():
            raise
        return gzip.open(gz, "rt", encoding="utf-8")


def read_transcript(path: str | Path) -> Iterator[dict]:
    """Records of a transcript, oldest first: its rotated segments, then the active file
    ``path``. A path ending in ``.gz`` reads that one segment. A truncated last line (killed
    run) is skipped."""
    path = Path(path)
    if path.name.endswith(".gz"):
        files = [path]
    else:
        files = segments(path) + ([path] if path.is_file() else [])
    for f in files:
        with _open_segment(f) as fh:
            for line in fh:
                line = line.strip()
                if not line:
                    continue
                try:
                    yield json.loads(line)
                except json.JSONDecodeError:
                    continue


def tier_counts(path: str | Path, after: Optional[dict] = None) -> dict:
    """``{tier: {"calls": records, "failures": records with failure}}`` of a transcript (one record
    per sent call), or of its records written after ``after``, a :meth:`TranscriptWriter.position`
    (e.g. an evaluation's, after training's last checkpoint)."""
    path = Path(path)
    first_segment = int(after.get("segments", 0) or 0) if after else 0
    files = [p for k, p in _segments_by_index(path).items() if k >= first_segment]
    files += [path] if path.is_file() else []
    out: dict = {}
    for j, f in enumerate(files):
        with (gzip.open(f, "rb") if f.name.endswith(".gz") else open(f, "rb")) as fh:
            if j == 0 and after:  # the file that was active at ``after``: its later bytes only
                fh.seek(int(after.get("bytes", 0) or 0))
            for line in fh:
                try:
                    rec = json.loads(line)
                except ValueError:  # a truncated last line (killed run)
                    continue
                c = out.setdefault(str(rec.get("tier", "?")), {"calls": 0, "failures": 0})
                c["calls"] += 1
                c["failures"] += int(bool(rec.get("failure")))
    return out


def transcript_bytes(path: str | Path) -> int:
    """Bytes on disk of a transcript: its segments and the active file."""
    path = Path(path)
    return sum(p.stat().st_size for p in segments(path) + ([path] if path.is_file() else []))
