"""What one WebSocket may send: messages of a few KB, at a bounded rate, as JSON objects.

Every socket shares the event loop that steps every live drive, so a socket
that sends huge or endless messages must not be able to make anyone's tick
late. The transport refuses oversized frames before reading them (see
``server.api.limits.UVICORN``); this module also checks what arrives, and
paces each socket: past its burst it is read at a fixed rate of messages,
the rest waiting in its own buffers (TCP pushes back on the sender). A socket
without a running drive has little to say, so it is paced far more slowly.
"""

from __future__ import annotations

import json
from typing import Any

from starlette.websockets import WebSocket, WebSocketDisconnect

from server.clock import Clock

MAX_MESSAGE_BYTES = 4096  # a control or position message is under 100 bytes
# Messages a second, sustained, and at once: while a socket's drive runs (the page sends
# at most 20 a second, a tracker 10), and while it has none (a "begin", now and then).
DRIVE_RATE, DRIVE_BURST = 50.0, 50.0
IDLE_RATE, IDLE_BURST = 5.0, 10.0


class BadMessage(ValueError):
    """A message that is not a JSON object: answered with an error, the drive goes on."""


class Pace:
    """A token bucket on the app's clock: ``burst`` messages at once, then ``rate`` a second.

    A socket starts idle; ``driving()`` lifts its rate while its drive runs.
    """

    def __init__(self, clock: Clock, rate: float = IDLE_RATE, burst: float = IDLE_BURST) -> None:
        self.clock, self.rate, self.burst = clock, rate, burst
        self.tokens = burst
        self.at = clock.monotonic()

    def driving(self, on: bool = True) -> None:
        """Pace the socket for a running drive (``on``), or for none."""
        self._refill()
        self.rate, self.burst = (DRIVE_RATE, DRIVE_BURST) if on else (IDLE_RATE, IDLE_BURST)
        # A drive starts with its whole burst; an idle socket keeps no more than its own.
        self.tokens = self.burst if on else min(self.tokens, self.burst)

    def _refill(self) -> None:
        now = self.clock.monotonic()
        self.tokens = min(self.burst, self.tokens + (now - self.at) * self.rate)
        self.at = now

    async def take(self, cost: float = 1.0) -> None:
        """Wait until the socket may have ``cost`` more messages handled."""
        self._refill()
        while self.tokens < cost - 1e-9:  # tokens are sums of float refills
            await self.clock.sleep_until(self.at + (cost - self.tokens) / self.rate)
            self._refill()
        self.tokens = max(self.tokens - cost, 0.0)


async def receive(ws: WebSocket, pace: Pace) -> dict[str, Any]:
    """The socket's next message as a JSON object, once its pace allows.

    Raises ``WebSocketDisconnect`` when the peer has gone (or sent more
    than ``MAX_MESSAGE_BYTES``, which closes the socket with 1009) and
    ``BadMessage`` for anything else that is not a JSON object.
    """
    await pace.take()
    message = await ws.receive()
    if message["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(message.get("code", 1000), message.get("reason"))
    text = message.get("text")
    if text is None:
        raw = message.get("bytes") or b""
        if len(raw) > MAX_MESSAGE_BYTES:
            await _too_big(ws)
        try:
            text = raw.decode()
        except UnicodeDecodeError:
            raise BadMessage("messages are JSON text") from None
    if len(text) > MAX_MESSAGE_BYTES:
        await _too_big(ws)
    try:
        msg = json.loads(text)
    except ValueError:
        raise BadMessage("that message is not JSON; send a JSON object with a type") from None
    if not isinstance(msg, dict):
        raise BadMessage("messages are JSON objects with a type")
    return msg


async def _too_big(ws: WebSocket) -> None:
    await ws.close(code=1009, reason=f"messages are at most {MAX_MESSAGE_BYTES} bytes")
    raise WebSocketDisconnect(1009)
