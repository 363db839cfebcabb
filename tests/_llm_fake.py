"""A local OpenAI-compatible chat-completions server for the LLM tests: scripted replies, recorded requests."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import pytest

ENV_VARS = (
    "FRAME_LLM_BASE_URL",
    "OPENAI_BASE_URL",
    "FRAME_LLM_MODEL",
    "FRAME_LLM_API_KEY",
    "OPENAI_API_KEY",
    "FRAME_LLM_CACHE_DIR",
)


@dataclass
class Reply:
    """One scripted answer: HTTP status, the assistant content (or a raw body), and a delay before answering."""

    content: str | None = None
    status: int = 200
    delay_s: float = 0.0
    raw_body: bytes | None = None


@dataclass
class FakeServer:
    url: str
    replies: list[Reply] = field(default_factory=list)
    requests: list[dict[str, Any]] = field(default_factory=list)
    headers: list[dict[str, str]] = field(default_factory=list)

    def script(self, *replies: Reply) -> None:
        self.replies[:] = list(replies)


def completion_body(content: str) -> bytes:
    """A chat-completion response body whose one choice says ``content``."""
    return json.dumps(
        {
            "id": "x",
            "object": "chat.completion",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": content}}],
        }
    ).encode()


@pytest.fixture
def server() -> Iterator[FakeServer]:
    """A server on a free loopback port (``server.url`` ends in ``/v1``); registered for every test in conftest."""
    state = FakeServer(url="")

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args: Any) -> None:  # keep test output clean
            pass

        def do_POST(self) -> None:
            n = int(self.headers.get("Content-Length", "0"))
            body = json.loads(self.rfile.read(n))
            state.requests.append({"path": self.path, **body})
            state.headers.append(dict(self.headers))
            reply = (
                state.replies.pop(0) if len(state.replies) > 1 else (state.replies[0] if state.replies else Reply("{}"))
            )
            if reply.delay_s:
                time.sleep(reply.delay_s)
            data = (
                reply.raw_body
                if reply.raw_body is not None
                else (
                    completion_body(reply.content or "")
                    if reply.status == 200
                    else json.dumps({"error": {"message": "boom"}}).encode()
                )
            )
            try:
                self.send_response(reply.status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the client gave up (timeout test)

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    httpd.daemon_threads = True
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    state.url = f"http://127.0.0.1:{httpd.server_address[1]}/v1"
    try:
        yield state
    finally:
        httpd.shutdown()
        httpd.server_close()
