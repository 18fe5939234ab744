"""Any OpenAI-compatible chat-completions server (vLLM, SGLang, Ollama, llama.cpp server,
or a hosted API) through the official ``openai`` client (``AsyncOpenAI``).

Each call is one ``chat.completions.create`` with the prompt as the user message (after an
optional system message). Retries: HTTP 429, 5xx, timeouts and connection errors are
retried up to ``max_retries`` times with exponential back-off ``retry_backoff_s · 2^i``
(a server's ``Retry-After`` header, in seconds, is honoured when it is longer); other
errors fail at once. The client's own retry loop is switched off so that this one is the
only one. Concurrency is bounded by a semaphore of ``max_concurrency``. Errors never raise:
they come back as ``Completion(text=None, error=...)``.
"""

from __future__ import annotations

import asyncio
import os
import time
from typing import Optional

from ..parsing import edge_json_schema, haps_json_schema
from .base import Completion, LLMBackend, Request

DUMMY_API_KEY = "EMPTY"  # local servers (vLLM, SGLang, llama.cpp) accept any key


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
        )
        async with self._sem:
            for attempt in range(self.max_retries + 1):
                attempts = attempt + 1
                try:
                    resp = await client.chat.completions.create(**self._kwargs(request))
                    text = _content(resp)
                    if text is None:
                        error = "empty_response"
                        break
                    return Completion(text, None, time.perf_counter() - t0, attempts)
                except retryable as exc:
                    error = _describe(exc)
                    if attempt < self.max_retries:
                        await asyncio.sleep(max(self.retry_backoff_s * 2**attempt, _retry_after_s(exc)))
                except Exception as exc:  # noqa: BLE001 - never crash the run on a bad answer
                    error = _describe(exc)
                    break
        return Completion(None, error, time.perf_counter() - t0, attempts)

    async def aclose(self) -> None:
        if self._client is not None:
            try:
                await self._client.close()
            finally:
                self._client = None


def _content(resp) -> Optional[str]:
    try:
        choice = resp.choices[0]
        text = choice.message.content
    except (AttributeError, IndexError, TypeError):
        return None
    return text if isinstance(text, str) else None


def _describe(exc: BaseException) -> str:
    status = getattr(exc, "status_code", None)
    name = type(exc).__name__
    return f"{name}({status})" if status is not None else f"{name}: {str(exc)[:200]}"


def _retry_after_s(exc: BaseException) -> float:
    resp = getattr(exc, "response", None)
    try:
        return min(float(resp.headers.get("retry-after", 0.0)), 60.0)
    except (AttributeError, TypeError, ValueError):
        return 0.0
