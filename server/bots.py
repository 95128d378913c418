"""Test bots: take a study through the HTTP API as participants would.

Each bot starts from the study link, consents, reads the instructions,
answers the qualifying questions (from the study's configuration when an
experimenter token is given, else by trying the options in turn), plays
every trial under its policy and finishes. Every write is retried with the
same request id until the server confirms it, as the browser does.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np

from server.api import timing
from server.registry import Registry, UnknownName

Policy = Callable[[dict[str, Any], random.Random], str]
READING_S = 10.0  # a watching bot's time on the consent form and instructions (people take longer)
GIVE_UP_S = 600.0  # a bot retries one request this long (a person might wait that long too)


def _always(choice: str) -> Policy:
    return lambda clip, rng: choice


POLICIES: Registry[Policy] = Registry("bot policy")


def register_policy(name: str, policy: Policy) -> Policy:
    """A stateless policy: ``(clip, rng) -> "yield" | "pass"``."""
    return POLICIES.register(name, policy)


register_policy("always-yield", _always("yield"))
register_policy("always-pass", _always("pass"))
register_policy("random", lambda clip, rng: rng.choice(["yield", "pass"]))


class _Stateless:
    def __init__(self, policy: Policy) -> None:
        self.policy = policy

    def choose(self, clip: dict[str, Any], rng: random.Random) -> str:
        return self.policy(clip, rng)

    def observe(self, clip: dict[str, Any], outcome: dict[str, Any]) -> None:
        pass


def policy_names() -> list[str]:
    from server import humans

    return [*POLICIES.names(), *humans.names()]


def make_player(name: str) -> Any:
    """A bot's chooser: a stateless policy, or a simulated human that learns as it goes."""
    if name in POLICIES:
        return _Stateless(POLICIES.get(name))
    from server.humans.online import Player

    return Player(name)


@dataclass
class Tally:
    started: int = 0
    completed: int = 0
    screened_out: int = 0
    trials: int = 0
    errors: int = 0
    retries: int = 0
    choice_ms: list[float] = field(default_factory=list)
    # Of each of those choices: the server's Server-Timing phases (api/timing.py), and the
    # bot's retries before the answer it got.
    choice_phases: list[dict[str, float]] = field(default_factory=list)
    choice_retries: list[int] = field(default_factory=list)
    acked: list[str] = field(default_factory=list)  # request ids of choices the server confirmed
    # What the server confirmed of each of those choices: the participant, the trial, the answer.
    confirmed: list[dict[str, Any]] = field(default_factory=list)
    clip_ms: list[float] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, **counts: int) -> None:
        with self.lock:
            for k, v in counts.items():
                setattr(self, k, getattr(self, k) + v)


class Bot:
    def __init__(
        self,
        client: httpx.Client,
        study: str,
        player: Any,
        seed: int,
        tally: Tally,
        answers: dict[str, str],
        watch: float,
        on_trial: Callable[[], None] | None = None,
    ) -> None:
        self.c, self.study, self.player, self.tally = client, study, player, tally
        self.seed = seed
        self.rng: random.Random | None = None  # drawn at the first clip (``_generator``)
        self.answers, self.watch = answers, watch
        self.on_trial = on_trial
        self.token = ""
        self.retried = 0  # this bot's retries so far

    def _generator(self, first_clip: dict[str, Any]) -> random.Random:
        """The bot's generator, from the run's seed and the participant's first clip.

        Bots run several at a time, so which bot becomes which arrival (and so meets
        which trials) depends on timing; seeded by what its arrival shows it, a bot's
        every choice is a function of the run's seed and the participant it became, and
        a run's data are the same from the same seed however the threads interleave.
        """
        frames = json.dumps(first_clip["frames"], separators=(",", ":"))
        return random.Random(f"{self.seed}:{hashlib.sha256(frames.encode()).hexdigest()}")

    def _send(self, method: str, path: str, body: dict[str, Any] | None = None) -> httpx.Response:
        """Send, retrying transport errors and 5xx with the same body (same request id), as
        the page does: after the Retry-After a busy server asks for, else backing off to
        2 s; for at most ``GIVE_UP_S``."""
        deadline, delay = time.monotonic() + GIVE_UP_S, 0.2
        while True:
            try:
                r = self.c.request(method, path, json=body)
            except httpx.TransportError:
                r = None
            if r is not None and r.status_code < 500:
                return r
            if time.monotonic() > deadline:
                raise RuntimeError(f"{method} {path}: no answer in {GIVE_UP_S:.0f} s of retries")
            self.tally.add(retries=1)
            self.retried += 1
            asked = r.headers.get("retry-after", "") if r is not None else ""
            time.sleep(min(float(asked), 60.0) if asked.isdigit() else delay)
            delay = min(2 * delay, 2.0)

    def _write(self, path: str, **body: Any) -> dict[str, Any]:
        r = self._send(
            "POST", f"/api/p/{self.token}/{path}", {"request_id": uuid.uuid4().hex, **body}
        )
        r.raise_for_status()
        return r.json()

    def run(self, turn: threading.Event | None = None, done: threading.Event | None = None) -> None:
        """Take the study as one participant. ``turn``/``done``: wait for ``turn`` before
        arriving and set ``done`` once past the questions (allocated or screened out), so
        bots chained this way arrive and are allocated in order."""
        try:
            if turn is not None:
                turn.wait()
            state = self._arrive()
        finally:
            if done is not None:
                done.set()
        self._trials(state)

    def _arrive(self) -> dict[str, Any]:
        """Start, consent, read the instructions and answer the questions."""
        r = self._send(
            "POST",
            f"/api/studies/{self.study}/start",
            {"params": {"PROLIFIC_PID": f"bot-{uuid.uuid4().hex[:16]}"}},
        )
        r.raise_for_status()
        state = r.json()
        self.token = state["token"]
        self.tally.add(started=1)
        if self.watch:  # reading the consent form and the instructions
            time.sleep(READING_S * self.watch)
        state = self._write("consent", agree=True)
        state = self._write("instructions")
        tried: dict[str, int] = {}
        while state["step"]["kind"] == "question":
            q = state["content"]
            options = q["options"]
            given = self.answers.get(q["id"]) or options[tried.get(q["id"], 0) % len(options)]
            tried[q["id"]] = tried.get(q["id"], 0) + 1
            state = self._write("answer", question=q["id"], answer=given)["state"]
        return state

    def _trials(self, state: dict[str, Any]) -> None:
        while state["step"]["kind"] == "trial":
            t0 = time.perf_counter()
            r = self._send("GET", f"/api/p/{self.token}/trial")
            r.raise_for_status()
            clip = r.json()
            with self.tally.lock:
                self.tally.clip_ms.append(1e3 * (time.perf_counter() - t0))
            if self.watch:
                time.sleep(self.watch * (len(clip["frames"]) - 1) * clip["dt"] + 0.5 * self.watch)
            if self.rng is None:
                self.rng = self._generator(clip)
            choice = self.player.choose(clip, self.rng)
            t0, retried = time.perf_counter(), self.retried
            request_id = uuid.uuid4().hex
            r = self._send(
                "POST",
                f"/api/p/{self.token}/choice",
                {
                    "request_id": request_id,
                    "trial": clip["trial"],
                    "choice": choice,
                    "reaction_ms": 500.0,
                },
            )
            r.raise_for_status()
            out = r.json()
            with self.tally.lock:
                self.tally.choice_ms.append(1e3 * (time.perf_counter() - t0))
                self.tally.choice_phases.append(timing.parse(r.headers.get("server-timing", "")))
                self.tally.choice_retries.append(self.retried - retried)
                self.tally.acked.append(request_id)
                self.tally.confirmed.append(
                    {"request_id": request_id, "token": self.token, "choice": choice}
                    | {k: v for k, v in out.items() if k != "frames"}
                )
            self.tally.add(trials=1)
            if self.on_trial is not None:
                self.on_trial()
            self.player.observe(clip, out)
            if self.watch:
                time.sleep(self.watch * (len(out["frames"]) - 1) * clip["dt"])
            state = self._write("next")
        outcome = state["step"].get("outcome")
        self.tally.add(
            completed=int(outcome == "completed"), screened_out=int(outcome == "screened-out")
        )


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spawn_server(
    db: str, port: int, workers: int = 1, env: dict[str, str] | None = None
) -> subprocess.Popen:
    """``influence serve`` in a child process on 127.0.0.1:``port``, quiet, ready once
    :func:`wait_until_up` returns."""
    cmd = [
        sys.executable,
        "-m",
        "server.cli",
        "serve",
        "--db",
        db,
        "--port",
        str(port),
        "--workers",
        str(workers),
        "--log-level",
        "warning",
    ]
    return subprocess.Popen(
        cmd, env={**os.environ, **(env or {})}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def wait_until_up(url: str, timeout: float = 60.0) -> None:
    """Return once the server at ``url`` answers its health check; raise after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            if httpx.get(f"{url}/healthz").status_code == 200:
                return
        except httpx.TransportError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError(f"no server answered at {url} within {timeout:.0f} s")
        time.sleep(0.2)


def _percentile(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 2) if values else None


def slowest(
    choice_ms: list[float], phases: list[dict[str, float]], retries: list[int], k: int = 3
) -> list[dict[str, float]]:
    """The ``k`` slowest choices as the bot waited for them, each with the server's phases
    of the answer it got (lookup, simulation, frames, commit), ``retries`` (the bot's
    tries before it, each failed or refused, and its waits between them) and
    ``outside``: the rest of the wait, spent before the route ran or after it returned
    (the event loop, the network, the bot, and the retries)."""
    order = sorted(range(len(choice_ms)), key=choice_ms.__getitem__, reverse=True)[:k]
    return [
        {"ms": round(choice_ms[i], 1), **{p: round(v, 1) for p, v in phases[i].items()},
         "outside": round(choice_ms[i] - sum(phases[i].values()), 1), "retries": retries[i]}
        for i in order
    ]  # fmt: skip


def run_bots(
    url: str,
    study: str,
    n: int,
    concurrency: int,
    policy: str = "random",
    seed: int = 0,
    token: str | None = None,
    watch: float = 0.0,
    timeout: float = 120.0,
    acks: bool = False,
    on_trial: Callable[[], None] | None = None,
    in_order: bool = False,
) -> dict[str, Any]:
    """Run ``n`` bots, ``concurrency`` at a time; returns the tally as plain data.

    ``watch`` scales the time a bot spends watching each clip and outcome
    (1.0 = real time, 0 = not at all). ``acks``: also return the request ids of the
    choices the server confirmed (``acked``) and what it answered to each (``confirmed``).
    ``on_trial()`` hears of each confirmed choice (from the bots' threads). ``in_order``:
    the bots arrive, and are allocated, one after another (the trials still run
    ``concurrency`` at a time), which makes a run's data a function of its seed alone.
    """
    if policy not in policy_names():
        raise UnknownName(f"unknown bot policy {policy!r}; registered: {', '.join(policy_names())}")
    tally = Tally()
    headers = {"authorization": f"Bearer {token}"} if token else {}
    limits = httpx.Limits(
        max_connections=concurrency + 4, max_keepalive_connections=concurrency + 4
    )
    with httpx.Client(base_url=url, timeout=timeout, limits=limits) as client:
        answers: dict[str, str] = {}
        if token:
            r = client.get(f"/api/admin/studies/{study}", headers=headers)
            r.raise_for_status()
            answers = {q["id"]: q["answer"] for q in r.json()["config"]["questions"]}

        # In order: bot i arrives once bot i - 1 is past its questions, so arrival i is
        # allocated i-th; with what a bot does drawn from its first clip (``_generator``),
        # the study's data are then the same from the same seed however many run at once.
        passed = [threading.Event() for _ in range(n)]

        def one(i: int) -> None:
            turn = passed[i - 1] if in_order and i else None
            try:
                player = make_player(policy)
                Bot(client, study, player, seed, tally, answers, watch, on_trial).run(
                    turn, passed[i]
                )
            except Exception as exc:  # a bot's failure is counted and reported, not raised
                tally.add(errors=1)
                with tally.lock:
                    if len(tally.messages) < 10:
                        tally.messages.append(f"{type(exc).__name__}: {exc}")
            finally:
                passed[i].set()  # the next bot's turn, whatever became of this one

        t0 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=concurrency) as pool:
            list(pool.map(one, range(n)))
        wall = time.perf_counter() - t0
    return {
        "started": tally.started,
        "completed": tally.completed,
        "screened_out": tally.screened_out,
        "trials": tally.trials,
        "errors": tally.errors,
        "retries": tally.retries,
        "p50_ms": _percentile(tally.choice_ms, 50),
        "p99_ms": _percentile(tally.choice_ms, 99),
        "clip_p50_ms": _percentile(tally.clip_ms, 50),
        "clip_p99_ms": _percentile(tally.clip_ms, 99),
        "slowest_choices": slowest(tally.choice_ms, tally.choice_phases, tally.choice_retries),
        "wall_s": round(wall, 2),
        "trials_per_s": round(tally.trials / wall, 2) if wall > 0 else None,
        "error_messages": tally.messages,
        **({"acked": tally.acked, "confirmed": tally.confirmed} if acks else {}),
    }
