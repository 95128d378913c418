"""The server's transport limits, the same for every way the app is served."""

from __future__ import annotations

from typing import Any

from server.realtime.limits import MAX_MESSAGE_BYTES

# uvicorn's options for every way the app is served (``influence serve``, the tests):
# WebSocket frames over the limit are refused from their header, before their payload
# is read, and compression is off so a small frame cannot inflate past it.
UVICORN: dict[str, Any] = {
    "ws_max_size": MAX_MESSAGE_BYTES,
    "ws_per_message_deflate": False,
    "h11_max_incomplete_event_size": 16 * 1024,
}
