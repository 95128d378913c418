"""Simulated trials shared across hosts in Redis: every server's cache reads a trial
any host simulated before simulating it again.

A participant's requests reach whichever host the load balancer picks, so the host that
takes a choice is often not the one whose cache simulated the clip; without a shared
store it simulates the whole trial again while the participant waits. Redis, not the
database, holds them (docs/architecture.md says why): a simulated trial is a cache entry
that any host can recompute from its spec, so it expires (``ttl_s``) and may be evicted,
and ~25 kB a trial stays off the write path of the database that stores what
participants did.

Trials are stored as data, never as pickles: a value read from a shared service is not
trusted to run code. Arrays keep their exact float64 bytes, so a trial read back is
bit-for-bit the one simulated.
"""

from __future__ import annotations

import base64
import json
import zlib
from typing import Any

import numpy as np

from server.study.trial import Clip, Outcome

SimulatedTrial = tuple[Clip, dict[str, Outcome]]
TTL_S = 3600  # a trial is needed for minutes: its clip, then the choice after it
PREFIX = "influence:trial:"
_ARRAYS = {"start", "states", "controls", "robot_action"}


def _array(a: np.ndarray) -> dict[str, Any]:
    a = np.ascontiguousarray(a, dtype=np.float64)
    return {"shape": list(a.shape), "f8": base64.b64encode(a.tobytes()).decode()}


def _unarray(d: dict[str, Any]) -> np.ndarray:
    return np.frombuffer(base64.b64decode(d["f8"]), dtype=np.float64).reshape(d["shape"]).copy()


def _fields(obj: Any) -> dict[str, Any]:
    return {k: _array(v) if k in _ARRAYS else v for k, v in vars(obj).items()}


def _unfields(d: dict[str, Any]) -> dict[str, Any]:
    return {k: _unarray(v) if k in _ARRAYS else v for k, v in d.items()}


def encode(trial: SimulatedTrial) -> bytes:
    """A simulated trial as compressed JSON (exact: arrays as their float64 bytes)."""
    clip, outcomes = trial
    data = {"clip": _fields(clip), "outcomes": {c: _fields(o) for c, o in outcomes.items()}}
    return zlib.compress(json.dumps(data, separators=(",", ":")).encode(), level=1)


def decode(blob: bytes) -> SimulatedTrial:
    """The trial ``encode`` stored; raises ``ValueError`` on anything else."""
    try:
        data = json.loads(zlib.decompress(blob))
        clip = Clip(**_unfields(data["clip"]))
        outcomes = {c: Outcome(**_unfields(o)) for c, o in data["outcomes"].items()}
    except (zlib.error, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"not a stored trial: {exc}") from exc
    return clip, outcomes


class RedisTrials:
    """Simulated trials in Redis at ``url``, each kept ``ttl_s`` seconds under
    ``prefix`` + its key. A store that cannot be reached is a miss, never an error:
    the trial is simulated instead."""

    def __init__(self, url: str, ttl_s: int = TTL_S, prefix: str = PREFIX) -> None:
        import redis

        self._redis = redis.Redis.from_url(url, socket_timeout=2.0, socket_connect_timeout=2.0)
        self._errors: tuple[type[Exception], ...] = (redis.RedisError, OSError)
        self.url, self.ttl_s, self.prefix = url, ttl_s, prefix

    def reachable(self) -> str | None:
        """Why the store cannot be used, or None if it can."""
        try:
            self._redis.ping()
        except self._errors as exc:
            return f"cannot reach the trial store at {self.url}: {exc}"
        return None

    def get(self, key: str) -> SimulatedTrial | None:
        try:
            blob = self._redis.get(self.prefix + key)
        except self._errors:
            return None
        if blob is None:
            return None
        try:
            return decode(bytes(blob))  # type: ignore[arg-type]
        except ValueError:
            return None  # not ours (or damaged): simulated again

    def put(self, key: str, trial: SimulatedTrial) -> None:
        try:
            self._redis.set(self.prefix + key, encode(trial), ex=self.ttl_s)
        except self._errors:
            pass  # the next host to need it simulates it

    def close(self) -> None:
        self._redis.close()
