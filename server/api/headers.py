"""The headers every HTTP answer carries: the security policy, caching, the worker's name.

Plain ASGI rather than ``@app.middleware("http")``: Starlette's ``BaseHTTPMiddleware``
runs each request through a task group and memory streams on the event loop, which
under a burst of arrivals added up to tens of milliseconds of loop time that every
waiting choice sat behind.
"""

from __future__ import annotations

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

# No inline script, nothing from another origin: pages load only this server's files.
SECURITY_HEADERS = {
    "content-security-policy": (
        "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
        "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'"
    ),
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
    "x-frame-options": "DENY",
    "cross-origin-opener-policy": "same-origin",
}


def cache_control(path: str) -> str | None:
    """What a browser or proxy may keep of the answer at ``path`` (None: the default)."""
    if path.startswith("/static/"):
        # Revalidate every time: an upgraded server must not run yesterday's modules.
        return "no-cache"
    if path.startswith("/api/") and not path.startswith("/api/scenarios/"):
        # Participants' data and the experimenter's: no browser or proxy may keep a copy.
        return "no-store"
    return None


class ResponseHeaders:
    """ASGI middleware: adds ``SECURITY_HEADERS`` (where the route set none of its own),
    the path's cache policy and ``x-worker`` (which worker process answered: several
    share a port with ``--workers``)."""

    def __init__(self, app: ASGIApp, worker: str) -> None:
        self.app, self.worker = app, worker

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        cache = cache_control(scope["path"])

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for key, value in SECURITY_HEADERS.items():
                    headers.setdefault(key, value)
                if cache is not None:
                    headers["cache-control"] = cache
                headers["x-worker"] = self.worker
            await send(message)

        await self.app(scope, receive, send_with_headers)
