"""The choice's Server-Timing header over real HTTP, and how the bots read it."""

from __future__ import annotations

from server.api.timing import parse
from server.bots import slowest
from tests.participant_client import Walker, rid


def test_a_choice_answer_says_how_long_each_phase_of_it_took_on_the_server(http, live):
    w = Walker(http, "demo")
    w.qualify()
    clip = http.get(f"/api/p/{w.token}/trial").json()
    r = w.post("choice", {"request_id": rid(), "trial": clip["trial"], "choice": "yield",
                          "reaction_ms": 700})  # fmt: skip
    assert r.status_code == 200
    phases = parse(r.headers["server-timing"])
    assert list(phases) == ["lookup", "simulation", "frames", "commit"]
    assert all(ms >= 0 for ms in phases.values())
    assert "server-timing" not in http.get(f"/api/p/{w.token}").headers


def test_parse_reads_durations_and_leaves_out_entries_without_one():
    assert parse("db;dur=5.5, cache;desc=hit, app;desc=x;dur=2") == {"db": 5.5, "app": 2.0}
    assert parse("") == {}
    assert parse("db;dur=fast") == {}


def test_slowest_lists_the_slowest_choices_with_the_wait_outside_the_route():
    ms = [10.0, 90.0, 30.0]
    phases = [{"commit": 4.0}, {"lookup": 20.0, "commit": 50.0}, {}]
    assert slowest(ms, phases, [0, 1, 0], k=2) == [
        {"ms": 90.0, "lookup": 20.0, "commit": 50.0, "outside": 20.0, "retries": 1},
        {"ms": 30.0, "outside": 30.0, "retries": 0},
    ]
