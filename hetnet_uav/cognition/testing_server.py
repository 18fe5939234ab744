"""A small local OpenAI-compatible chat-completions server for tests and benchmarks.

``FakeChatServer`` speaks ``POST /v1/chat/completions`` (and ``GET /v1/models``) on
127.0.0.1 with a free port, one thread per request (so concurrent requests overlap). By
default it answers like the rule backend would (so a run against it behaves sensibly);
a ``responder`` can script any reply: status code, delay, free text, broken JSON, a body
dripped a byte at a time (``drip_s``) or an answer padded to any size (``pad_to``).
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Callable, Optional, Union

from .backends.rule import RuleEdgeBackend, RuleHapsBackend


@dataclass
class Reply:
    """What the server sends for one request."""

    content: Optional[str] = None  # assistant message text (status 200)
    status: int = 200
    delay_s: float = 0.0  # sleep before answering [s]
    raw_body: Optional[bytes] = None  # sent verbatim instead of a chat.completion JSON
    headers: dict = field(default_factory=dict)
    drip_s: float = 0.0  # slow-drip mode: the body goes out one byte every drip_s [s] (headers at once)
    pad_to: int = 0  # huge-answer mode: the content padded with spaces to this many characters


Responder = Callable[[dict, int], Union[Reply, str]]


def rule_responder(request: dict, index: int) -> Reply:
    """Answer as the rule backend would, from the last user message."""
    prompt = request["messages"][-1]["content"]
    if "[Role]: You are the HAPS" in prompt:
        return Reply(RuleHapsBackend().answer(prompt))
    return Reply(RuleEdgeBackend().answer(prompt))


def _completion_body(content: str, model: str) -> bytes:
    body = {
        "id": "chatcmpl-local",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": model,
        "choices": [
            {"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": content}}
        ],
        "usage": {"prompt_tokens": 0, "completion_tokens": 0, "total_tokens": 0},
    }
    return json.dumps(body).encode()


class FakeChatServer:
    """Local chat-completions server.

    :param responder: ``f(request_json, request_index) -> Reply | str`` (default: rule answers)
    :param latency_s: extra delay added to every reply [s]
    """

    def __init__(self, responder: Optional[Responder] = None, latency_s: float = 0.0):
        self.responder = responder or rule_responder
        self.latency_s = float(latency_s)
        self.requests: list[dict] = []
        self.authorization: list[str] = []  # Authorization header of each request
        self.in_flight = 0
        self.max_in_flight = 0
        self._lock = threading.Lock()
        self._server: Optional[ThreadingHTTPServer] = None
        self._thread: Optional[threading.Thread] = None
        self._stopping = threading.Event()  # ends the drips of a stopped server
        self.body_bytes_sent: list[int] = []  # body bytes each finished POST wrote before it ended

    @property
    def base_url(self) -> str:
        if self._server is None:
            raise RuntimeError("server not started")
        return f"http://127.0.0.1:{self._server.server_address[1]}/v1"

    def start(self) -> "FakeChatServer":
        outer = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args):  # quiet
                pass

            def _send(self, status: int, body: bytes, headers: dict, drip_s: float = 0.0) -> int:
                """Send the reply; returns the body bytes written."""
                self.send_response(status)
                self.send_header("Content-Type", headers.pop("Content-Type", "application/json"))
                self.send_header("Content-Length", str(len(body)))
                for k, v in headers.items():
                    self.send_header(k, v)
                self.end_headers()
                if drip_s <= 0:
                    self.wfile.write(body)
                    return len(body)
                self.wfile.flush()
                for i in range(len(body)):
                    if outer._stopping.wait(drip_s):
                        return i
                    self.wfile.write(body[i:i + 1])
                    self.wfile.flush()
                return len(body)

            def do_GET(self):
                if self.path.rstrip("/").endswith("/models"):
                    self._send(
                        200,
                        json.dumps({"object": "list", "data": [{"id": "local", "object": "model"}]}).encode(),
                        {},
                    )
                else:
                    self._send(404, b'{"error": "not found"}', {})

            def do_POST(self):
                length = int(self.headers.get("Content-Length", 0))
                raw = self.rfile.read(length)
                if len(raw) < length:  # the client went away mid-request (cancelled call)
                    self.close_connection = True
                    return
                if not self.path.rstrip("/").endswith("/chat/completions"):
                    self._send(404, b'{"error": "not found"}', {})
                    return
                try:
                    req = json.loads(raw)
                except ValueError:
                    self._send(400, b'{"error": "bad request"}', {})
                    return
                with outer._lock:
                    index = len(outer.requests)
                    outer.requests.append(req)
                    outer.authorization.append(self.headers.get("Authorization", ""))
                    outer.in_flight += 1
                    outer.max_in_flight = max(outer.max_in_flight, outer.in_flight)
                try:
                    reply = outer.responder(req, index)
                    if isinstance(reply, str):
                        reply = Reply(reply)
                    delay = outer.latency_s + reply.delay_s
                    if delay > 0:
                        time.sleep(delay)
                    if reply.raw_body is not None:
                        body = reply.raw_body
                    elif reply.status == 200:
                        content = (reply.content or "").ljust(reply.pad_to)
                        body = _completion_body(content, req.get("model", "local"))
                    else:
                        body = json.dumps(
                            {
                                "error": {
                                    "message": f"status {reply.status}",
                                    "type": "server_error",
                                    "code": reply.status,
                                }
                            }
                        ).encode()
                    sent = 0
                    try:
                        sent = self._send(reply.status, body, dict(reply.headers), reply.drip_s)
                    except (BrokenPipeError, ConnectionResetError):  # client gave up (timeout)
                        pass
                    with outer._lock:
                        outer.body_bytes_sent.append(sent)
                finally:
                    with outer._lock:
                        outer.in_flight -= 1

        class Server(ThreadingHTTPServer):
            daemon_threads = True
            request_queue_size = 256
            allow_reuse_address = True

            def handle_error(self, request, client_address):  # a client that hung up is no error
                import sys

                if not isinstance(sys.exc_info()[1], (BrokenPipeError, ConnectionResetError)):
                    super().handle_error(request, client_address)

        self._server = Server(("127.0.0.1", 0), Handler)
        self._thread = threading.Thread(
            target=self._server.serve_forever, name="fake-chat-server", daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stopping.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None

    def __enter__(self) -> "FakeChatServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
