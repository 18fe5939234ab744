"""The records of ``llm_transcript.jsonl`` (fields: :mod:`.transcript`) and their encoding.

:func:`record` builds the record of one decided call as a dict and :func:`json_line` encodes
it (``json.dumps(record, ensure_ascii=False)`` and a newline): the reference. A tick's edge
calls to a synchronous backend are decided together and share most of their fields, so
:class:`BatchEncoder` encodes each *group* of fields once (the batch's, a caller's, a prompt's,
an answer's) with the same encoder and joins the groups. A JSON object is its ``"key": value``
pairs joined by ``", "`` between braces, so a joined line is byte for byte the reference's
(``tests/test_cognition_records.py``).
"""

from __future__ import annotations

import hashlib
import json
import math
from binascii import hexlify
from itertools import chain, repeat
from json.encoder import encode_basestring
from typing import Optional, Sequence

#: the keys of a record, in order (a HAPS record ends with ``haps_reward``)
FIELDS = ("session", "reset", "tier", "caller", "caller_name", "sim_time_s", "request_step", "resolved_step",
          "applied_step", "prompt", "prompt_sha256", "answer", "error", "parsed", "outcome", "failure",
          "wall_latency_s", "sim_latency_s", "backend", "model", "attempts")
#: scheduler statuses of a call that is not a failure when nothing was parsed
NOT_FAILED = ("discarded", "unresolved")

_ENCODER = json.JSONEncoder(ensure_ascii=False)  # json.dumps(..., ensure_ascii=False), built once


def prompt_hash(prompt: str) -> str:
    """SHA-256 hex digest of the prompt text (UTF-8)."""
    return hashlib.sha256(prompt.encode("utf-8")).hexdigest()


def json_line(rec: dict) -> str:
    """``json.dumps(rec, ensure_ascii=False) + "\\n"``: one transcript line."""
    return _ENCODER.encode(rec) + "\n"


def json_str(text: Optional[str]) -> str:
    """A string (or None) as ``json.dumps(..., ensure_ascii=False)`` writes it."""
    return "null" if text is None else encode_basestring(text)


def record(session: str, reset: int, request, request_step: int, step: int, status: str, completion,
           outcome: Optional[str], parsed, dt_s: float, backend, haps_reward: Optional[float] = None) -> dict:
    """The record of a call whose fate was decided at ``step``.

    :param request: the call's :class:`.backends.base.Request`, sent at ``request_step``
    :param status: the scheduler's ``apply``, ``discarded``, ``unresolved``, ``late_dropped`` or ``timeout``
    :param completion: the backend's answer, or None when none came back
    :param outcome: the parse's status (``ok``, ``clipped``, a reason, ``error``); None: ``status``
    :param parsed: the parsed weights (3,) or directive names, None when nothing was applied
    :param dt_s: control period [s] (the simulated latency is a whole number of steps)
    :param haps_reward: the HAPS tier's R_T^HAPS at the request (written for ``tier == "haps"``)
    """
    c, applied = completion, status == "apply"
    rec = {
        "session": session,
        "reset": reset,
        "tier": request.tier,
        "caller": request.caller,
        "caller_name": "HAPS" if request.caller < 0 else f"UAV-{request.caller}",
        "sim_time_s": round(float(request.sim_time_s), 9),
        "request_step": request_step,
        "resolved_step": step,
        "applied_step": step if applied else None,
        "prompt": request.prompt,
        "prompt_sha256": prompt_hash(request.prompt),
        "answer": None if c is None else c.text,
        "error": None if c is None else c.error,
        "parsed": None if parsed is None else list(parsed),
        "outcome": outcome if outcome is not None else status,
        "failure": parsed is None and status not in NOT_FAILED,
        "wall_latency_s": None if c is None else round(float(c.wall_latency_s), 6),
        "sim_latency_s": round(float((step - request_step) * dt_s), 9) if applied else None,
        "backend": getattr(backend, "name", None),
        "model": getattr(backend, "model", None),
        "attempts": None if c is None else c.attempts,
    }
    if request.tier == "haps":
        rec["haps_reward"] = haps_reward if haps_reward is not None and math.isfinite(haps_reward) else None
    return rec


def _pairs(fields: dict) -> bytes:
    """``"key": value, ...`` of ``fields`` as the reference encodes them (the object without braces)."""
    return _ENCODER.encode(fields)[1:-1].encode("utf-8")


class BatchEncoder:
    """The lines of a batch of edge calls decided at one step, equal to :func:`json_line` of
    their :func:`record` (see the module doc).

    :param role_line: the text every prompt of a batch with ``bodies`` starts with
    :param num_callers: callers 0 .. M-1 whose ``caller`` group is kept for the run
    """

    def __init__(self, role_line: str, num_callers: int):
        self.role_line = role_line
        self._role_sha = hashlib.sha256(role_line.encode("utf-8"))
        # the prompt field up to the role line's end (no closing quote: the body follows)
        self._role_json = b'"prompt": ' + encode_basestring(role_line)[:-1].encode("utf-8")
        self._who = [self._caller(u) for u in range(int(num_callers))]
        self._head: tuple = (None, b"")  # ((session, reset), the line's first group)

    @staticmethod
    def _caller(u: int) -> bytes:
        return _pairs({"caller": u, "caller_name": "HAPS" if u < 0 else f"UAV-{u}"}) + b", "

    def prompt_groups(self, prompts: Sequence[str], bodies: Optional[Sequence[str]] = None) -> tuple:
        """The ``"prompt": ..., "prompt_sha256": ...`` group of each prompt in pieces ``(open,
        texts, middle, digests)``: prompt j's group is ``open + texts[j] + middle + digests[j] + '"'``.
        ``bodies``: each prompt after :attr:`role_line`, printable ASCII without ``"`` and ``\\``
        (:func:`.prompts.is_plain`), whose JSON is itself with ``\\n`` for each newline: no escaping
        pass, and the SHA-256 goes on from the role line's state."""
        if bodies is None:
            return (b'"prompt": ', [json_str(p).encode("utf-8") for p in prompts], b', "prompt_sha256": "',
                    [prompt_hash(p).encode("ascii") for p in prompts])
        texts, digests, sha_copy = [], [], self._role_sha.copy
        for body in bodies:
            raw = body.encode("ascii")
            h = sha_copy()
            h.update(raw)
            texts.append(raw.replace(b"\n", b"\\n"))
            digests.append(hexlify(h.digest()))
        return self._role_json, texts, b'", "prompt_sha256": "', digests

    def prompt_groups_of(self, requests) -> tuple:
        """:meth:`prompt_groups` of a :class:`.backends.base.RequestBatch` (its bodies when it has them)."""
        if requests.bodies is None:
            return self.prompt_groups(requests.prompts)
        return self.prompt_groups(None, requests.bodies)

    def lines(self, session: str, reset: int, callers: Sequence[int], prompt_groups: tuple,
              request_step: int, step: int, sim_time_s: float, wall_latency_s: float, dt_s: float, backend,
              answers: Sequence[tuple], answer_of: Sequence[int], discarded: Sequence[bool]) -> list[bytes]:
        """The lines (as chunks: their concatenation is the lines) of calls ``j`` with caller
        ``callers[j]``, prompt ``j`` of :meth:`prompt_groups`, discarded or applied at ``step``, and
        the answer ``answers[answer_of[j]] = (completion, outcome, parsed)`` (equal answers share one)."""
        if self._head[0] != (session, reset):
            head = _pairs({"session": session, "reset": reset, "tier": "edge"})
            self._head = ((session, reset), b"{" + head + b", ")
        when = {"sim_time_s": round(float(sim_time_s), 9), "request_step": request_step,
                "resolved_step": step}
        sim_latency = round(float((step - request_step) * dt_s), 9)
        model = {"backend": getattr(backend, "name", None), "model": getattr(backend, "model", None)}

        def tail(k: int, disc: bool) -> bytes:  # from the answer to the line's end
            c, outcome, parsed = answers[k]
            fields = {"answer": c.text, "error": c.error,
                      "parsed": None if disc or parsed is None else list(parsed),
                      "outcome": "discarded" if disc else outcome, "failure": parsed is None and not disc,
                      "wall_latency_s": round(float(wall_latency_s), 6),
                      "sim_latency_s": None if disc else sim_latency, **model, "attempts": c.attempts}
            return b'", ' + _pairs(fields) + b"}\n"

        n, who, n_who = len(callers), self._who, len(self._who)
        n_discarded = sum(discarded)
        # the groups that depend on the answer (per distinct answer: few) and on the fate
        if n_discarded < n:
            applied_mid = _pairs({**when, "applied_step": step}) + b", "
            applied_end = [tail(k, False) for k in range(len(answers))]
        if n_discarded:
            discarded_mid = _pairs({**when, "applied_step": None}) + b", "
            discarded_end = [tail(k, True) for k in range(len(answers))]
        if n_discarded == 0:  # the usual resolution: every call applied
            ends, mids = [applied_end[k] for k in answer_of], repeat(applied_mid, n)
        elif n_discarded == n:  # flights that ended with their calls outstanding
            ends, mids = [discarded_end[k] for k in answer_of], repeat(discarded_mid, n)
        else:
            ends = [discarded_end[k] if d else applied_end[k] for k, d in zip(answer_of, discarded)]
            mids = [discarded_mid if d else applied_mid for d in discarded]
        if n and min(callers) >= 0 and max(callers) < n_who:
            whos = [who[u] for u in callers]
        else:
            whos = [who[u] if 0 <= u < n_who else self._caller(u) for u in callers]
        opening, texts, middle, digests = prompt_groups
        columns = (repeat(self._head[1], n), whos, mids, repeat(opening, n), texts, repeat(middle, n),
                   digests, ends)
        return list(chain.from_iterable(zip(*columns)))  # line j: the j-th chunk of each column
