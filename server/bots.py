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
import math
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
from typing import Any, ClassVar
from urllib.parse import parse_qs, urlsplit

import httpx
import numpy as np

from server.api import timing
from server.registry import Registry, UnknownName
from server.study import steps
from server.study.config import PLACEHOLDER_CODES

Policy = Callable[[dict[str, Any], random.Random], str]
READING_S = 10.0  # a watching bot's time on the consent form and instructions (people take longer)
PACES = ("fixed", "people")
# ``pace="people"``: a watching bot's reading time is READING_S times a factor drawn
# uniformly from this range, and each reaction time (clip end to choice) is lognormal
# with this median and spread, clipped to the range, as people's vary. "fixed": every
# bot reads READING_S and reacts in REACTION_S, so bots that start together stay in step.
READING_RANGE = (0.5, 1.5)
REACTION_S = 0.5
REACTION_MEDIAN_S, REACTION_SIGMA, REACTION_RANGE_S = 1.0, 0.5, (0.3, 4.0)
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


PLANTED = "planted"  # passes with a planted probability (``server.humans.planted``)


def policy_names() -> list[str]:
    from server import humans

    return [*POLICIES.names(), PLANTED, *humans.names()]


def make_player(
    name: str, population: Any = None, planted: Any = None, seed: int = 0, index: int = 0
) -> Any:
    """A bot's chooser: a stateless policy, a planted participant (``planted``, drawing from
    ``(seed, index)``), or a simulated human that learns as it goes (one person of
    ``population`` for a population type; None: the shipped population)."""
    if name in POLICIES:
        return _Stateless(POLICIES.get(name))
    if name == PLANTED:
        from server.humans.planted import PlantedPlayer

        return PlantedPlayer(planted, seed, index)
    from server.humans.online import Player

    return Player(name, population)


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
    exits: dict[str, int] = field(default_factory=dict)  # how many bots ended at each exit
    reports: list[dict[str, Any]] = field(default_factory=list)  # each bot's, by its number
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, **counts: int) -> None:
        with self.lock:
            for k, v in counts.items():
                setattr(self, k, getattr(self, k) + v)


class Stuck(RuntimeError):
    """The server's step is one a bot cannot take, or did not move on when it should."""


# What a bot's browser measures at the requirements check before it reads the study's
# requirements: a laptop's window, a mouse and a keyboard, a 60 Hz display.
BROWSER = {"width": 1280, "height": 800, "pointer": "fine", "keyboard": True, "fps": 60.0}
REPEATS = 50  # the same step this many times in a row: the bot is going round in circles


def measurements(requirements: dict[str, Any]) -> dict[str, Any]:
    """What the bot reports at the requirements check: ``BROWSER``, raised to whatever
    ``requirements`` (the check step's content) asks, so it passes any of them."""
    return {
        "width": max(BROWSER["width"], int(requirements.get("min_width") or 0)),
        "height": max(BROWSER["height"], int(requirements.get("min_height") or 0)),
        "pointer": "fine",  # meets both input rules (fine-pointer, keyboard-or-pointer)
        "keyboard": True,
        "fps": max(BROWSER["fps"], float(requirements.get("min_fps") or 0.0)),
    }


def survey_answer(item: dict[str, Any], rng: random.Random) -> str | float:
    """An answer to survey ``item`` (its content as the survey step shows it) that its
    checks take: one of a choice's options or a Likert scale's points, a whole number in
    a number item's range, a short text within its length."""
    kind = item["kind"]
    if kind == "choice":
        return rng.choice(item["options"])
    if kind == "likert":
        return rng.choice(item["scale"])
    if kind == "number":
        low, high = item.get("min"), item.get("max")
        low = low if low is not None else (high - 50 if high is not None else 18)
        high = high if high is not None else low + 50
        whole = range(math.ceil(low), math.floor(high) + 1)
        return float(rng.choice(whole)) if whole else float(low)
    if kind == "text":
        return "Answered by a test bot."[: int(item.get("max_length") or 1)]
    raise Stuck(f"survey item {item.get('id')!r} is of a kind bots do not know: {kind!r}")


def _error_body(r: httpx.Response) -> dict[str, Any]:
    try:
        body = r.json()
    except ValueError:
        return {}
    return body if isinstance(body, dict) else {}


class Bot:
    """One participant, taking whatever step the server says is theirs until an exit.

    It follows the ``step`` of each state the server returns (never a page order of its
    own), so it goes through any study the server runs online: the requirements check
    (with measurements meeting the requirements), consent, the instructions, the
    qualifying questions (the right answer from ``answers`` where known, else trying
    the options in turn as a naive participant would), every trial (an attention check
    as its screen asks), the survey (every item answered) and the exit it reaches.
    ``journey`` keeps what it met, step by step, for a dry run's account.
    """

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
        index: int = 0,
        params: dict[str, str] | None = None,
        pace: str = "fixed",
    ) -> None:
        self.c, self.study, self.player, self.tally = client, study, player, tally
        # The pace's own generator: drawing times never moves the choices' draws.
        self.pace = pace
        self._times = random.Random(f"{seed}:{index}:pace")
        self.seed, self.index = seed, index
        self.rng: random.Random | None = None  # drawn at the first clip (``_generator``)
        self.answers, self.watch = answers, watch
        self.on_trial = on_trial
        self.params = params or {}  # more link parameters (a preview's key)
        self.token = ""
        self.retried = 0  # this bot's retries so far
        self.step: dict[str, Any] = {}  # the last step the server gave
        self.journey: list[dict[str, Any]] = []
        self.exit: dict[str, Any] | None = None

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
        if r.is_error:  # the server's reason, which raise_for_status would leave out
            raise Stuck(f"POST {path} at step {self.step}: {r.status_code} {r.text[:300]}")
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
        if state is not None and state["step"]["kind"] != "done":
            self._walk(state)
        self._ended()

    def _arrive(self) -> dict[str, Any] | None:
        """Start, and take the steps before the trials (the check, consent, instructions,
        questions); None if the study took no one (paused, closed, full: ``exit`` says)."""
        params = {"PROLIFIC_PID": f"bot-{uuid.uuid4().hex[:16]}", **self.params}
        r = self._send("POST", f"/api/studies/{self.study}/start", {"params": params})
        body = _error_body(r)
        if r.status_code == 403 and "reason" in body:  # what the study link's page shows
            exit = body.get("exit") or {}
            self.exit = {"outcome": body["reason"], "at": "start", **exit}
            self.journey.append({"kind": "start", "refused": body["reason"], **exit})
            return None
        r.raise_for_status()
        state = r.json()
        self.token = state["token"]
        self.tally.add(started=1)
        self.journey.append({"kind": "start", "title": state["title"], "trials": state["trials"]})
        return self._walk(state, only=("check", "consent", "instructions", "question"))

    # The bot's page for each step kind of the journey (``study/steps.py``), as the page has
    # a module for each: a kind without one cannot be declared without a test failing.
    TAKES: ClassVar[dict[str, str]] = {
        "check": "_check",
        "consent": "_consent",
        "instructions": "_instructions",
        "question": "_question",
        "practice": "_drive",
        "drive": "_drive",
        "trial": "_trial",
        "survey": "_survey",
        "done": "_done",
    }

    def _walk(self, state: dict[str, Any], only: tuple[str, ...] | None = None) -> dict[str, Any]:
        """Take the server's steps from ``state`` until the exit (or a step not in ``only``)."""
        repeats = 0
        while True:
            step = state["step"]
            try:
                kind = steps.parse(step).kind
            except ValueError:  # pydantic's ValidationError: a step the journey does not have
                raise Stuck(f"the server gave a step the journey does not have: {step}") from None
            repeats = repeats + 1 if step == self.step else 0
            self.step = step
            if kind == "done":
                self._done(state)
                return state
            if only is not None and kind not in only:
                return state
            if repeats >= REPEATS:
                raise Stuck(f"the server gave step {step} {REPEATS} times in a row")
            state = getattr(self, self.TAKES[kind])(state)

    def _done(self, state: dict[str, Any]) -> dict[str, Any]:
        """The exit: its outcome, code and link, as the page shows them."""
        content = state["content"]
        self.exit = {"outcome": state["step"]["outcome"], "at": "end"} | {
            k: content[k] for k in ("code", "redirect_url") if content.get(k)
        }
        self.journey.append({"kind": "done", **self.exit, "debrief": bool(content.get("debrief"))})
        return state

    def _drive(self, state: dict[str, Any]) -> dict[str, Any]:
        raise Stuck(
            f"step {state['step']['kind']!r}: an in-person study's drives are live (a wheel "
            "and pedals, or the keyboard); bots take online studies"
        )

    def _check(self, state: dict[str, Any]) -> dict[str, Any]:
        requirements = state["content"].get("requirements") or {}
        sent = measurements(requirements)
        after = self._write("check", **sent)
        passed = after["step"]["kind"] != "check"
        self.journey.append(
            {"kind": "check", "requirements": requirements, "sent": sent, "passed": passed}
        )
        if not passed:
            raise Stuck(f"the requirements check refused {sent}: {after['content']}")
        return after

    def _consent(self, state: dict[str, Any]) -> dict[str, Any]:
        if self.watch:  # reading the consent form and the instructions
            factor = self._times.uniform(*READING_RANGE) if self.pace == "people" else 1.0
            time.sleep(READING_S * factor * self.watch)
        self.journey.append({"kind": "consent", "chars": len(state["content"].get("text", ""))})
        return self._write("consent", agree=True)

    def _instructions(self, state: dict[str, Any]) -> dict[str, Any]:
        self.journey.append(
            {"kind": "instructions", "settings": list(state["content"].get("settings", []))}
        )
        return self._write("instructions")

    def _question(self, state: dict[str, Any]) -> dict[str, Any]:
        q = state["content"]
        entry = next(
            (e for e in self.journey if e["kind"] == "question" and e["id"] == q["id"]), None
        )
        if entry is None:
            entry = {"kind": "question", "id": q["id"], "text": q["text"],
                     "options": len(q["options"]), "tries": []}  # fmt: skip
            self.journey.append(entry)
        tried = [t["answer"] for t in entry["tries"]]
        known = self.answers.get(q["id"])
        # The right answer where known (and not already refused: the study may have
        # changed since), else the next option not yet tried, as someone guessing would.
        untried = [o for o in q["options"] if o not in tried]
        given = known if known in untried else (untried or q["options"])[0]
        out = self._write("answer", question=q["id"], answer=given)
        entry["tries"].append({"answer": given, "correct": out["correct"]})
        return out["state"]

    def _trial(self, state: dict[str, Any]) -> dict[str, Any]:
        if state["step"].get("phase") == "outcome":  # resumed after the choice: go on
            return self._write("next")
        t0 = time.perf_counter()
        r = self._send("GET", f"/api/p/{self.token}/trial")
        r.raise_for_status()
        clip = r.json()
        with self.tally.lock:
            self.tally.clip_ms.append(1e3 * (time.perf_counter() - t0))
        reaction_s = self._reaction_s()
        if self.watch:
            time.sleep(self.watch * ((len(clip["frames"]) - 1) * clip["dt"] + reaction_s))
        if self.rng is None:
            self.rng = self._generator(clip)
        asked = clip.get("attention")
        # An attention check states its answer on screen: the bot gives it, and its
        # player neither chooses nor learns (the check is no interaction of the study's).
        choice = asked if asked else self.player.choose(clip, self.rng)
        t0, retried = time.perf_counter(), self.retried
        request_id = uuid.uuid4().hex
        r = self._send(
            "POST",
            f"/api/p/{self.token}/choice",
            {
                "request_id": request_id,
                "trial": clip["trial"],
                "choice": choice,
                "reaction_ms": round(1e3 * reaction_s, 1),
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
        self.journey.append(
            {"kind": "trial", "trial": clip["trial"], "setting": clip["setting"],
             "interaction": clip["interaction"], "choice": choice, "attention": asked,
             "attention_correct": out.get("attention_correct"), "points": out["points"],
             "score": out["running_score"]}
        )  # fmt: skip
        if self.on_trial is not None:
            self.on_trial()
        if not asked:
            self.player.observe(clip, out)
        if self.watch:
            time.sleep(self.watch * (len(out["frames"]) - 1) * clip["dt"])
        return self._write("next")

    def _reaction_s(self) -> float:
        """Seconds from the clip's end to the choice (see ``PACES``)."""
        if self.pace != "people":
            return REACTION_S
        lo, hi = REACTION_RANGE_S
        return min(
            max(self._times.lognormvariate(math.log(REACTION_MEDIAN_S), REACTION_SIGMA), lo), hi
        )

    def _survey(self, state: dict[str, Any]) -> dict[str, Any]:
        rng = self.rng or random.Random(f"{self.seed}:survey")
        items = state["content"]["items"]
        answers = {item["id"]: survey_answer(item, rng) for item in items}
        self.journey.append(
            {"kind": "survey",
             "items": [{**{k: item.get(k) for k in ("id", "kind", "text", "required")},
                        "answer": answers[item["id"]]} for item in items]}
        )  # fmt: skip
        return self._write("survey", answers=answers)

    def _ended(self) -> None:
        outcome = (self.exit or {}).get("outcome")
        with self.tally.lock:
            if outcome is not None:
                self.tally.exits[outcome] = self.tally.exits.get(outcome, 0) + 1
        self.tally.add(
            completed=int(outcome == "completed"), screened_out=int(outcome == "screened-out")
        )

    def report(self, error: str | None = None) -> dict[str, Any]:
        """What became of this bot: its exit (with the code and redirect it was given),
        its trials and attention checks, and where it was screened out or stopped."""
        trials = [e for e in self.journey if e["kind"] == "trial"]
        checks = [e for e in trials if e["attention"]]
        questions = [e for e in self.journey if e["kind"] == "question"]
        out: dict[str, Any] = {
            "bot": self.index,
            "exit": (self.exit or {}).get("outcome"),
            **{k: v for k, v in (self.exit or {}).items() if k != "outcome"},
            "trials": len(trials),
            "attention_checks": len(checks),
            "attention_correct": sum(bool(e["attention_correct"]) for e in checks),
            "questions": {q["id"]: len(q["tries"]) for q in questions},
        }
        if out["exit"] == "screened-out" and questions:
            out["screened_out_at"] = questions[-1]["id"]
        if error is not None:
            out["error"] = error
            out["step"] = self.step
        return out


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


def _detail(r: httpx.Response) -> str:
    return str(_error_body(r).get("detail") or r.text[:200])


def experimenter_view(
    client: httpx.Client, study: str, token: str | None
) -> tuple[dict[str, Any] | None, str]:
    """Study ``study``'s configuration as ``token``'s holder may read it (any role in the
    study), or None and why not."""
    if not token:
        return None, "no experimenter token was given"
    r = client.get(f"/api/admin/studies/{study}", headers={"authorization": f"Bearer {token}"})
    if r.status_code != 200:
        return (
            None,
            f"the token cannot read the study's configuration ({r.status_code}: {_detail(r)})",
        )
    return r.json()["config"], ""


def _preview_key(client: httpx.Client, study: str, token: str) -> str:
    r = client.get(
        f"/api/admin/studies/{study}/links", headers={"authorization": f"Bearer {token}"}
    )
    r.raise_for_status()
    return parse_qs(urlsplit(r.json()["preview"]).query)["preview"][0]


def _counted(client: httpx.Client, study: str, token: str) -> int:
    """The participants the study's monitor counts (previews are never among them)."""
    r = client.get(
        f"/api/admin/studies/{study}/monitor",
        params={"limit": 1},
        headers={"authorization": f"Bearer {token}"},
    )
    r.raise_for_status()
    return int(r.json()["participants"])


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
    population: str | None = None,
    planted: str | None = None,
    dry_run: bool = False,
    pace: str = "fixed",
) -> dict[str, Any]:
    """Run ``n`` bots, ``concurrency`` at a time; returns the tally as plain data.

    ``watch`` scales the time a bot spends watching each clip and outcome
    (1.0 = real time, 0 = not at all); ``pace`` whether watching bots read and react in
    step (``"fixed"``) or each at its own drawn times (``"people"``, see ``PACES``).
    ``acks``: also return the request ids of the choices the server confirmed
    (``acked``) and what it answered to each (``confirmed``).
    ``on_trial()`` hears of each confirmed choice (from the bots' threads). ``in_order``:
    the bots arrive, and are allocated, one after another (the trials still run
    ``concurrency`` at a time), which makes a run's data a function of its seed alone.
    ``population``: the population file each bot of a population type is drawn from
    (None: the shipped one). ``planted``: the spec of the ``planted`` policy (bot ``i``
    draws from ``(seed, i)``, so with ``in_order`` bot ``i`` is arrival ``i``).

    ``token``: an experimenter's, with a role in the study: the bots then give the
    qualifying questions' right answers (else they answer as naive participants, and
    ``answers`` says why). ``dry_run``: the bots take the study's preview link (the
    token is needed to read it), so nothing they do counts: previews are left out of
    the monitor, the exports and the quotas. The tally then has ``dry_run``: the first
    bot's ``journey`` (every step it met) and the monitor's counts before and after.

    ``exits``: how many bots ended at each exit; ``bots``: each bot's report
    (``Bot.report``), by number.
    """
    if pace not in PACES:
        raise ValueError(f"unknown pace {pace!r}; one of {', '.join(PACES)}")
    if policy not in policy_names():
        raise UnknownName(f"unknown bot policy {policy!r}; registered: {', '.join(policy_names())}")
    if (policy == PLANTED) != (planted is not None):
        raise ValueError("--planted SPEC goes with --policy planted, and only with it")
    people = None
    spec = None
    if policy == PLANTED:
        from server.humans.planted import parse

        spec = parse(str(planted))
    elif policy not in POLICIES:
        from server import humans
        from server.humans.population import load

        people = load(population) if humans.takes_person(policy) else None
    tally = Tally()
    limits = httpx.Limits(
        max_connections=concurrency + 4, max_keepalive_connections=concurrency + 4
    )
    with httpx.Client(base_url=url, timeout=timeout, limits=limits) as client:
        config, why = experimenter_view(client, study, token)
        if config is not None and config.get("mode", "online") != "online":
            raise ValueError(
                f"study {study!r} is {config['mode']}: its drives are live, and bots take "
                "online studies"
            )
        answers = {q["id"]: q["answer"] for q in config["questions"]} if config else {}
        params: dict[str, str] = {}
        counted_before = None
        if dry_run:
            if config is None or token is None:
                raise ValueError(
                    "a dry run takes the study's preview link, which needs an experimenter "
                    f"token with a role in the study (--token or INFLUENCE_TOKEN): {why}"
                )
            params = {"preview": _preview_key(client, study, token)}
            counted_before = _counted(client, study, token)

        # In order: bot i arrives once bot i - 1 is past its questions, so arrival i is
        # allocated i-th; with what a bot does drawn from its first clip (``_generator``),
        # the study's data are then the same from the same seed however many run at once.
        passed = [threading.Event() for _ in range(n)]
        bots: list[Bot | None] = [None] * n

        def one(i: int) -> None:
            turn = passed[i - 1] if in_order and i else None
            error = None
            try:
                player = make_player(policy, people, spec, seed, i)
                bots[i] = Bot(client, study, player, seed, tally, answers, watch, on_trial,
                              index=i, params=params, pace=pace)  # fmt: skip
                bots[i].run(turn, passed[i])
            except Exception as exc:  # a bot's failure is counted and reported, not raised
                error = f"{type(exc).__name__}: {exc}"
                tally.add(errors=1)
                with tally.lock:
                    if len(tally.messages) < 10:
                        tally.messages.append(error)
            finally:
                passed[i].set()  # the next bot's turn, whatever became of this one
            bot = bots[i]
            report = bot.report(error) if bot is not None else {"bot": i, "error": error}
            with tally.lock:
                tally.reports.append(report)

        t0 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=concurrency) as pool:
            list(pool.map(one, range(n)))
        wall = time.perf_counter() - t0
        dry = None
        if dry_run and token is not None:
            first = bots[0]
            dry = {
                "preview": True,
                "journey": first.journey if first is not None else [],
                "counted_before": counted_before,
                "counted_after": _counted(client, study, token),
                "config": config,
            }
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
        "exits": dict(sorted(tally.exits.items())),
        "answers": "the study's configuration" if config else f"naive ({why})",
        "bots": sorted(tally.reports, key=lambda r: r["bot"]),
        **({"acked": tally.acked, "confirmed": tally.confirmed} if acks else {}),
        **({"dry_run": dry} if dry is not None else {}),
    }


# ---- what a run tells a person (``influence bots`` without --json) ----

SUMMARY = ("started", "completed", "screened_out", "trials", "errors", "retries", "p50_ms",
           "p99_ms", "clip_p50_ms", "clip_p99_ms", "wall_s", "trials_per_s")  # fmt: skip


def _exit_words(report: dict[str, Any]) -> str:
    words = [str(report.get("exit"))]
    if report.get("at") == "start":
        words.append("at the study link")
    if report.get("screened_out_at"):
        words.append(f"at question {report['screened_out_at']!r}")
    if report.get("code"):
        words.append(f"code {report['code']}")
    if report.get("redirect_url"):
        words.append(f"redirect {report['redirect_url']}")
    return ", ".join(words)


def bot_line(report: dict[str, Any]) -> str:
    """One bot's report as a line: its exit (code, redirect) or where it stopped, and how
    far it got."""
    if report.get("error"):
        step = report.get("step") or {}
        return f"bot {report['bot']}: error at step {step.get('kind', 'start')}: {report['error']}"
    line = f"bot {report['bot']}: {_exit_words(report)}; {report['trials']} trials"
    if report.get("attention_checks"):
        line += f", attention checks {report['attention_correct']}/{report['attention_checks']}"
    tries = report.get("questions") or {}
    if any(n > 1 for n in tries.values()):
        line += ", tries at the questions " + ", ".join(f"{q} {n}" for q, n in tries.items())
    return line


def summary(result: dict[str, Any]) -> str:
    """A run's tally for a person: the counts, the exits, and a line per bot."""
    lines = [f"{key:<16}{result[key]}" for key in SUMMARY if key in result]
    exits = ", ".join(f"{name} {n}" for name, n in result.get("exits", {}).items())
    lines.append(f"{'exits':<16}{exits or '(none)'}")
    lines.append(f"{'answers':<16}{result.get('answers')}")
    lines += [bot_line(r) for r in result.get("bots", [])]
    lines += [f"error: {m}" for m in result.get("error_messages", [])]
    return "\n".join(lines)


def _runs(names: list[str]) -> str:
    """``a a b a`` as ``a x2, b, a``: the order of a schedule's settings."""
    out: list[list[Any]] = []
    for name in names:
        if out and out[-1][0] == name:
            out[-1][1] += 1
        else:
            out.append([name, 1])
    return ", ".join(f"{name} x{k}" if k > 1 else name for name, k in out)


# Each participant outcome's exit in the study document.
EXIT_OF = {"completed": "completed", "screened-out": "screened_out", "withdrawn": "declined",
           "full": "full", "closed": "full", "unsupported": "unsupported"}  # fmt: skip


def _link(exit: dict[str, Any] | None, outcome: str) -> str:
    """An exit's code and redirect, and whether the code is still a new study's placeholder."""
    exit = exit or {}
    code = exit.get("code")
    parts = [f"code {code}" if code else "no code"]
    if code and code == PLACEHOLDER_CODES.get(EXIT_OF.get(outcome, "")):
        parts[0] += " (a new study's placeholder: Prolific will not know it)"
    if exit.get("redirect_url"):
        parts.append(f"redirect {exit['redirect_url']}")
    return ", ".join(parts)


def account(result: dict[str, Any]) -> str:
    """A dry run's account: what a real participant would have met, page by page (the
    first bot's journey), then the study's other exits and the run's tally."""
    dry = result["dry_run"]
    config = dry["config"] or {}
    lines = [
        f"Dry run of study {config.get('name')!r} on its preview link: previews count for "
        "nothing (not in the monitor, the exports or the quotas).",
        "What a participant meets:",
    ]
    page = 0

    def say(text: str) -> None:
        nonlocal page
        page += 1
        lines.append(f"{page:>3}. {text}")

    steps = dry["journey"]
    trials = [e for e in steps if e["kind"] == "trial"]
    for e in steps:
        kind = e["kind"]
        if kind == "start" and e.get("refused"):
            say(f"the study link: {e['refused']} ({_link(e, e['refused'])})")
        elif kind == "check":
            req = e["requirements"]
            sent = e["sent"]
            asks = (
                f"at least {req.get('min_width', 0)}x{req.get('min_height', 0)} px, "
                f"{req.get('input')}, at least {req.get('min_fps', 0):g} fps over "
                f"{req.get('probe_ms')} ms"
            )
            got = (f"{sent['width']}x{sent['height']}, pointer {sent['pointer']}, keyboard, "
                   f"{sent['fps']:g} fps")  # fmt: skip
            say(f"requirements check: {asks}; the bot reported {got}: "
                f"{'passed' if e['passed'] else 'refused'}")  # fmt: skip
        elif kind == "consent":
            say(f"consent form ({e['chars']} characters): agreed")
        elif kind == "instructions":
            say(f"instructions, showing the settings {', '.join(e['settings'])}")
        elif kind == "question":
            tries = "; ".join(
                f"{t['answer']!r} {'right' if t['correct'] else 'wrong'}" for t in e["tries"]
            )
            say(f"qualifying question {e['id']!r}: {e['text']!r} ({e['options']} options): {tries}")
        elif kind == "trial" and e is trials[0]:
            per_setting: dict[str, int] = {}
            for t in trials:
                if not t["attention"]:
                    per_setting[t["setting"]] = per_setting.get(t["setting"], 0) + 1
            checks = [t for t in trials if t["attention"]]
            say(f"{len(trials)} trials: "
                + ", ".join(f"{name} {k}" for name, k in per_setting.items())
                + (f", and {len(checks)} attention checks" if checks else ""))  # fmt: skip
            order = [f"[check: {t['attention']}]" if t["attention"] else t["setting"]
                     for t in trials]  # fmt: skip
            lines.append(f"       in this order: {_runs(order)}")
            for t in checks:
                lines.append(
                    f"       attention check at trial {t['trial'] + 1} ({t['setting']}): asks "
                    f"{t['attention']!r}; the bot chose {t['choice']!r}: "
                    f"{'right' if t['attention_correct'] else 'wrong'}"
                )
            lines.append(f"       final score {trials[-1]['score']:g}")
            bonus = config.get("bonus")
            if bonus:
                cents = round(100 * max(0.0, trials[-1]["score"]) * bonus["per_point"])
                if bonus.get("max") is not None:
                    cents = min(cents, round(100 * bonus["max"]))
                lines.append(f"       bonus at that score: {cents // 100}.{cents % 100:02d}")
        elif kind == "survey":
            say(f"survey, {len(e['items'])} items:")
            for item in e["items"]:
                need = "" if item["required"] else ", optional"
                answer = item["answer"]
                said = f"{answer:g}" if isinstance(answer, float) else repr(answer)
                lines.append(
                    f"       {item['id']} ({item['kind']}{need}): {item['text']!r}: {said}"
                )
        elif kind == "done":
            debrief = ", with the debrief" if e["debrief"] else ""
            say(f"exit {e['outcome']}: {_link(e, e['outcome'])}{debrief}")
    reached = {e["outcome"] for e in steps if e["kind"] == "done"}
    lines.append("The study's other exits:")
    for outcome, key in EXIT_OF.items():
        if outcome in reached or outcome == "closed":
            continue
        if key != "unsupported" or config.get("requirements"):
            lines.append(f"       {key}: {_link(config.get(key), outcome)}")
    lines.append(
        f"Counted participants on the monitor: {dry['counted_before']} before the dry run, "
        f"{dry['counted_after']} after."
    )
    lines.append(summary(result))
    return "\n".join(lines)
