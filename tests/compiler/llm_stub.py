"""A stub OpenAI-compatible chat server that replays recorded replies (for `costream draft`).

``with StubServer(replies) as s:`` serves ``POST {s.base_url}/chat/completions`` on
127.0.0.1 (a free port) from a thread; each request gets the next reply (the last one
again when they run out) and is kept in ``s.requests`` (the parsed JSON bodies) so a test
can check what was sent back. ``reject_response_format=True``: a request that asks for
structured output gets HTTP 400, as from a server that does not support it; ``delay_s``:
each answer comes that much later; ``finish_reason``: every answer's (``length``: cut off).

Also runnable, for a session by hand or the docs: ``python tests/compiler/llm_stub.py
REPLY_FILE...`` serves those files' contents in turn until interrupted.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


class StubServer:
    def __init__(
        self,
        replies: list[str],
        *,
        reject_response_format: bool = False,
        delay_s: float = 0.0,
        finish_reason: str = "stop",
    ) -> None:
        self.replies = list(replies)
        self.finish_reason = finish_reason
        self.delay_s = delay_s
        self.reject_response_format = reject_response_format
        self.requests: list[dict[str, Any]] = []
        self.rejected = 0
        self.authorization: list[str] = []
        stub = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: object) -> None:  # quiet
                pass

            def _send(self, code: int, body: dict[str, Any]) -> None:
                data = json.dumps(body).encode()
                self.send_response(code)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def do_POST(self) -> None:
                n = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(n) or b"{}")
                stub.authorization.append(self.headers.get("Authorization", ""))
                if not self.path.endswith("/chat/completions"):
                    self._send(404, {"error": {"message": f"no route {self.path}"}})
                    return
                if stub.reject_response_format and "response_format" in body:
                    stub.rejected += 1
                    self._send(
                        400,
                        {
                            "error": {
                                "message": "response_format is not supported",
                                "type": "invalid_request_error",
                            }
                        },
                    )
                    return
                stub.requests.append(body)
                time.sleep(stub.delay_s)
                i = min(len(stub.requests), len(stub.replies)) - 1
                text = stub.replies[i]
                self._send(
                    200,
                    {
                        "id": f"stub-{len(stub.requests)}",
                        "object": "chat.completion",
                        "created": 0,
                        "model": body.get("model", "stub"),
                        "choices": [
                            {
                                "index": 0,
                                "finish_reason": stub.finish_reason,
                                "message": {"role": "assistant", "content": text},
                            }
                        ],
                        "usage": {
                            "prompt_tokens": 1000,
                            "completion_tokens": 100,
                            "total_tokens": 1100,
                        },
                    },
                )

        self._server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)

    @property
    def base_url(self) -> str:
        host, port = self._server.server_address[:2]
        return f"http://{host}:{port}/v1"

    def __enter__(self) -> StubServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(timeout=5)


if __name__ == "__main__":  # pragma: no cover
    from pathlib import Path

    replies = [Path(p).read_text(encoding="utf-8") for p in sys.argv[1:]]
    with StubServer(replies) as s:
        print(s.base_url, flush=True)
        threading.Event().wait()
