"""How much a request may carry: body sizes per route family, and the server's transport limits.

A body over its limit is refused with 413 before it is read: from its
``Content-Length`` when it has one, else as soon as the bytes that arrived
pass the limit. So an anonymous sender cannot make the server read (or
parse, or store) megabytes, and an experimenter route reads at most 1 MB
before it checks who is asking.
"""

from __future__ import annotations

import json
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.realtime.limits import MAX_MESSAGE_BYTES

PARTICIPANT_BODY = 64 * 1024  # a choice or an answer is under 1 KB
ADMIN_BODY = 1024 * 1024  # a study configuration with long texts

# uvicorn's options for every way the app is served (``influence serve``, the tests):
# WebSocket frames over the limit are refused from their header, before their payload
# is read, and compression is off so a small frame cannot inflate past it.
UVICORN: dict[str, Any] = {
    "ws_max_size": MAX_MESSAGE_BYTES,
    "ws_per_message_deflate": False,
    "h11_max_incomplete_event_size": 16 * 1024,
}


def body_limit(path: str) -> int:
    return ADMIN_BODY if path.startswith("/api/admin") else PARTICIPANT_BODY


class BodyLimit:
    """ASGI middleware: 413 for a body over its route's limit, without reading it in full."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = body_limit(scope["path"])
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None:
            if not declared.isdigit():
                await _refuse(send, 400, "Content-Length must be a number of bytes")
                return
            if int(declared) > limit:
                await _refuse(send, 413, _too_large(limit))
                return
        # Without a length (chunked), read up to the limit here, then hand the body on.
        body, more = bytearray(), True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                await self.app(scope, _replay([message], receive), send)
                return
            body += message.get("body", b"")
            more = message.get("more_body", False)
            if len(body) > limit:
                await _refuse(send, 413, _too_large(limit))
                return
        first = {"type": "http.request", "body": bytes(body), "more_body": False}
        await self.app(scope, _replay([first], receive), send)


def _too_large(limit: int) -> str:
    return f"the request body is larger than this route takes ({limit // 1024} KB)"


def _replay(messages: list[Message], receive: Receive) -> Receive:
    """``receive`` that first gives back what was already read (then disconnects, as they come)."""
    pending = list(messages)

    async def replay() -> Message:
        return pending.pop(0) if pending else await receive()

    return replay


async def _refuse(send: Send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    headers = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
        (b"connection", b"close"),  # the rest of the body is never read
    ]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})
