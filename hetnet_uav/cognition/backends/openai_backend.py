"""Any OpenAI-compatible chat-completions server (vLLM, SGLang, Ollama, llama.cpp server,
or a hosted API) through the official ``openai`` client (``AsyncOpenAI``).

Each call is one ``chat.completions.create`` with the prompt as the user message (after an
optional system message). Retries: HTTP 429, 5xx, timeouts and connection errors are
retried up to ``max_retries`` times with exponential back-off ``retry_backoff_s · 2^i``
(a server's ``Retry-After`` header, in seconds, is honoured when it is longer); other
errors fail at once. The client's own retry loop is switched off so that this one is the
only one. Concurrency is bounded by a semaphore of ``max_concurrency``. Errors never raise:
they come back as ``Completion(text=None, error=...)``.

Bounds a server cannot push past: ``timeout_s`` is a *deadline* over each attempt's whole
request (connect, send, every read of the answer), not a per-read timeout, so a server that
drips its answer a byte at a time fails at ``timeout_s`` (error ``Timeout: deadline: ...``,
retried as a timeout). At most ``max_answer_bytes`` of the response body are read (``max_tokens``
is a request to the server, not a guarantee): a longer answer is a failure at once
(``answer_too_long: ...``, not retried) whose error holds a bounded excerpt of what came
(:data:`EXCERPT_CHARS`). The HTTP client's per-request INFO line is silenced (WARNING and
above pass).
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import time
from typing import Optional

from ..parsing import edge_json_schema, haps_json_schema
from .base import Completion, LLMBackend, Request

DUMMY_API_KEY = "EMPTY"  # local servers (vLLM, SGLang, llama.cpp) accept any key
EXCERPT_CHARS = 200  # of an over-long answer, kept in its error (and so in the transcript)
TRANSPORT_LOGGERS = ("httpx", "httpx2")  # the HTTP clients under the openai package (its version picks one)


class AnswerTooLong(Exception):
    """The response body passed ``max_answer_bytes``."""


class OpenAIBackend(LLMBackend):
    """Chat-completions backend. Construct anywhere; the client is created lazily on the
    event loop that first uses it."""

    name = "openai"
    is_async = True

    def __init__(
        self,
        *,
        model: str,
        base_url: str,
        api_key_env: str = "OPENAI_API_KEY",
        temperature: float = 0.0,
        max_tokens: int = 64,
        timeout_s: float = 30.0,
        max_answer_bytes: int = 65536,
        max_retries: int = 2,
        retry_backoff_s: float = 0.5,
        max_concurrency: int = 32,
        structured_output: bool = False,
        system_prompt: Optional[str] = None,
        extra_body: Optional[dict] = None,
    ):
        if not model:
            raise ValueError("llm.<tier>.model must name the served model for the openai backend")
        if max_concurrency < 1:
            raise ValueError(f"max_concurrency must be >= 1, got {max_concurrency}")
        if max_answer_bytes < 64:
            raise ValueError(f"max_answer_bytes must be >= 64, got {max_answer_bytes}")
        self.max_answer_bytes = int(max_answer_bytes)
        for name in TRANSPORT_LOGGERS:  # one INFO line per call otherwise
            logging.getLogger(name).setLevel(logging.WARNING)
        self.model, self.base_url = model, base_url
        self.api_key = os.environ.get(api_key_env) or DUMMY_API_KEY
        self.temperature, self.max_tokens, self.timeout_s = (
            float(temperature),
            int(max_tokens),
            float(timeout_s),
        )
        self.max_retries, self.retry_backoff_s = int(max_retries), float(retry_backoff_s)
        self.max_concurrency = int(max_concurrency)
        self.structured_output, self.system_prompt = bool(structured_output), system_prompt
        self.extra_body = dict(extra_body or {})
        import openai  # noqa: F401 - import now, not on the first (timed) call

        self._client = None
        self._sem: Optional[asyncio.Semaphore] = None

    @classmethod
    def from_config(cls, bcfg) -> "OpenAIBackend":
        extra = bcfg.get("extra_body") or {}
        try:
            from omegaconf import OmegaConf

            extra = OmegaConf.to_container(extra, resolve=True) if not isinstance(extra, dict) else extra
        except Exception:  # noqa: BLE001 - plain dict already
            pass
        return cls(
            model=bcfg.model,
            base_url=bcfg.base_url,
            api_key_env=bcfg.api_key_env,
            temperature=bcfg.temperature,
            max_tokens=bcfg.max_tokens,
            timeout_s=bcfg.timeout_s,
            max_answer_bytes=bcfg.get("max_answer_bytes", 65536),
            max_retries=bcfg.max_retries,
            retry_backoff_s=bcfg.get("retry_backoff_s", 0.5),
            max_concurrency=bcfg.max_concurrency,
            structured_output=bcfg.structured_output,
            system_prompt=bcfg.get("system_prompt"),
            extra_body=extra,
        )

    def _ensure_client(self):
        if self._client is None:
            from openai import AsyncOpenAI

            self._client = AsyncOpenAI(
                base_url=self.base_url, api_key=self.api_key, timeout=self.timeout_s, max_retries=0
            )
            self._sem = asyncio.Semaphore(self.max_concurrency)
        return self._client

    def _messages(self, prompt: str) -> list[dict]:
        msgs = [{"role": "system", "content": self.system_prompt}] if self.system_prompt else []
        return msgs + [{"role": "user", "content": prompt}]

    def _kwargs(self, request: Request) -> dict:
        kw = dict(
            model=self.model,
            messages=self._messages(request.prompt),
            temperature=self.temperature,
            max_tokens=self.max_tokens,
        )
        if self.structured_output:
            kw["response_format"] = (
                haps_json_schema(request.num_zones) if request.tier == "haps" else edge_json_schema()
            )
        if self.extra_body:
            kw["extra_body"] = self.extra_body
        return kw

    async def acomplete(self, request: Request) -> Completion:
        import openai

        client = self._ensure_client()
        t0 = time.perf_counter()
        attempts, error = 0, None
        retryable = (
            openai.RateLimitError,
            openai.InternalServerError,
            openai.APITimeoutError,
            openai.APIConnectionError,
            asyncio.TimeoutError,
        )
        async with self._sem:
            for attempt in range(self.max_retries + 1):
                attempts = attempt + 1
                try:
                    # the deadline covers the whole attempt, however slowly the bytes come
                    text = await asyncio.wait_for(self._attempt(client, request), self.timeout_s)
                    if text is None:
                        error = "empty_response"
                        break
                    return Completion(text, None, time.perf_counter() - t0, attempts)
                except retryable as exc:
                    error = _describe(exc, self.timeout_s)
                    if attempt < self.max_retries:
                        await asyncio.sleep(max(self.retry_backoff_s * 2**attempt, _retry_after_s(exc)))
                except Exception as exc:  # noqa: BLE001 - never crash the run on a bad answer
                    error = _describe(exc, self.timeout_s)
                    break
        return Completion(None, error, time.perf_counter() - t0, attempts)

    async def _attempt(self, client, request: Request) -> Optional[str]:
        """One request; the answer text (None: no message content). Reads at most
        ``max_answer_bytes`` of the body (:class:`AnswerTooLong` past them)."""
        async with client.chat.completions.with_streaming_response.create(**self._kwargs(request)) as resp:
            body, n = [], 0
            async for chunk in resp.iter_bytes():
                n += len(chunk)
                body.append(chunk)
                if n > self.max_answer_bytes:  # the answer's start when it shows, else the body's
                    head = b"".join(body).decode("utf-8", "replace")
                    at = head.find('"content":')
                    head = head[at if at >= 0 else 0:][:EXCERPT_CHARS]
                    raise AnswerTooLong(f"more than max_answer_bytes={self.max_answer_bytes} bytes; "
                                        f"begins {head!r}")
        try:
            data = json.loads(b"".join(body))
            text = data["choices"][0]["message"]["content"]
        except (ValueError, KeyError, IndexError, TypeError):
            return None
        return text if isinstance(text, str) else None

    async def aclose(self) -> None:
        if self._client is not None:
            try:
                await self._client.close()
            finally:
                self._client = None


def _describe(exc: BaseException, timeout_s: float) -> str:
    if isinstance(exc, asyncio.TimeoutError):
        return f"Timeout: deadline: no complete answer within timeout_s={timeout_s:g} s"
    if isinstance(exc, AnswerTooLong):
        return f"answer_too_long: {exc}"
    status = getattr(exc, "status_code", None)
    name = type(exc).__name__
    return f"{name}({status})" if status is not None else f"{name}: {str(exc)[:200]}"


def _retry_after_s(exc: BaseException) -> float:
    resp = getattr(exc, "response", None)
    try:
        return min(float(resp.headers.get("retry-after", 0.0)), 60.0)
    except (AttributeError, TypeError, ValueError):
        return 0.0
