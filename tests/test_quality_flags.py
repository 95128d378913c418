"""Quality flags through the real server on SQLite and PostgreSQL, its clock moved by the test:
a pace no person can keep (trials answered sooner than their clip lasts), reaction times
under the study's floor, on the monitor with their reasons and in the wide export."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import numpy as np
import pytest

from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from server.store.models import PARTICIPANT_STATUSES
from server.study.config import StudyConfig
from tests.participant_client import Walker, rid
from tests.studies import create_open_study

PASSWORD = "correct horse battery"
# What a page reports of a clip seen cleanly: a script can send it as well as a browser.
SEEN = {
    "frame_median_ms": 16.7, "frame_p95_ms": 18.0, "frame_max_ms": 20.0, "dropped_frames": 0,
    "hidden_ms": 0.0, "blur_events": 0, "replays": 0, "viewport_w": 1280, "viewport_h": 720,
    "device_pixel_ratio": 1.0,
}  # fmt: skip


@pytest.fixture
def watched(clocked) -> Iterator[tuple[httpx.Client, object]]:  # type: ignore[no-untyped-def]
    """The clocked server with the paper's 36-trial study "pace", and an admin's client."""
    live, clock = clocked
    with transaction(session_factory(make_engine(live.db_url))) as s:
        create_experimenter(s, "ada", PASSWORD, admin=True)
        create_open_study(s, StudyConfig(name="pace"))  # 3 settings x 12 trials, 3 s clips
    with httpx.Client(base_url=live.url, timeout=60) as http:
        r = http.post("/api/admin/token", json={"username": "ada", "password": PASSWORD})
        http.headers["authorization"] = f"Bearer {r.json()['token']}"
        yield http, clock


def _trials(w: Walker, clock, seconds: float, reactions: list[float]) -> None:  # type: ignore[no-untyped-def]
    """A trial per reaction time, each answered ``seconds`` after the step before (the
    server's clock)."""
    for reaction_ms in reactions:
        k = w.http.get(f"/api/p/{w.token}/trial").json()["trial"]
        clock.advance(seconds)
        body = {"request_id": rid(), "trial": k, "choice": "pass", "reaction_ms": reaction_ms,
                "quality": SEEN}  # fmt: skip
        assert w.post("choice", body).status_code == 200
        w.state = w.post("next", {"request_id": rid()}).json()


def test_a_script_doing_36_trials_in_42_s_is_flagged_on_the_monitor_and_in_the_export(watched):
    http, clock = watched
    script, person = Walker(http, "pace", PROLIFIC_PID="script"), Walker(http, "pace")
    script.qualify()
    _trials(script, clock, 42 / 36, [600] * 36)  # a plausible reaction, claimed
    assert script.state["status"] == "completed"
    person.qualify()
    _trials(person, clock, 12.0, [900] * 3)  # clip, choice, outcome: ~12 s each
    people = {
        p["external_id"]: p for p in http.get("/api/admin/studies/pace/monitor").json()["people"]
    }
    fast, slow = people["prolific:script"], people[None]
    assert fast["trials_done"] == 36 and fast["seconds_per_trial"] == pytest.approx(
        42 / 36, abs=0.1
    )
    assert fast["quality"] == {
        "flag": "check",
        "reasons": [
            "36 of 36 trials answered sooner than their clip lasts (the fastest 1.16 s after "
            "the step before, for a 3.0 s clip)"
        ],
    }
    assert slow["quality"] == {"flag": "ok", "reasons": []}
    wide = {
        w["external_id"]: w
        for w in http.get("/api/admin/studies/pace/export/wide?format=json&ids=raw").json()
    }
    assert (
        wide["prolific:script"]["quality"],
        wide["prolific:script"]["trials_faster_than_clip"],
    ) == ("check", 36)
    assert wide["prolific:script"]["quality_reasons"] == fast["quality"]["reasons"][0]
    assert (wide[None]["quality"], wide[None]["trials_faster_than_clip"]) == ("ok", 0)
    assert wide[None]["quality_reasons"] is None and wide[None]["median_reaction_ms"] == 900


def test_a_median_reaction_under_the_studys_floor_is_flagged_and_the_floor_is_configurable(watched):
    http, clock = watched
    quick, even = Walker(http, "pace", PROLIFIC_PID="quick"), Walker(http, "pace")
    quick.qualify()
    # A person's pace, but most answers in 150 ms or less (the mean, 397 ms, hides it).
    _trials(quick, clock, 12.0, [140, 150, 900])
    even.qualify()
    _trials(even, clock, 12.0, [120, 180, 400, 950])  # half under the floor, the median not
    people = {
        p["external_id"]: p for p in http.get("/api/admin/studies/pace/monitor").json()["people"]
    }
    assert people["prolific:quick"]["median_reaction_ms"] == np.median([140, 150, 900])
    assert people[None]["median_reaction_ms"] == np.median([120, 180, 400, 950]) == 290
    assert people[None]["mean_reaction_ms"] == pytest.approx(np.mean([120, 180, 400, 950]))
    assert people[None]["quality"] == {"flag": "ok", "reasons": []}

    def flag() -> dict:
        people = http.get("/api/admin/studies/pace/monitor").json()["people"]
        return next(p["quality"] for p in people if p["external_id"] == "prolific:quick")

    assert flag() == {
        "flag": "check",
        "reasons": ["median reaction 150 ms, under the study's floor of 200 ms"],
    }
    config = http.get("/api/admin/studies/pace").json()["config"]
    bad = http.put("/api/admin/studies/pace", json={**config, "min_median_reaction_ms": 0})
    assert bad.status_code == 422 and "min_median_reaction_ms" in bad.json()["detail"]
    lower = http.put("/api/admin/studies/pace", json={**config, "min_median_reaction_ms": 120})
    assert lower.status_code == 200
    assert flag() == {"flag": "ok", "reasons": []}
    higher = {**config, "min_median_reaction_ms": 400}
    assert http.put("/api/admin/studies/pace", json=higher).status_code == 200
    assert flag()["reasons"] == ["median reaction 150 ms, under the study's floor of 400 ms"]
    off = {**config, "min_median_reaction_ms": None}
    assert http.put("/api/admin/studies/pace", json=off).status_code == 200
    assert flag() == {"flag": "ok", "reasons": []}


def test_the_monitor_counts_every_status_and_the_options_list_them(watched):
    http, _ = watched
    m = http.get("/api/admin/studies/pace/monitor").json()
    assert list(m["by_status"]) == list(PARTICIPANT_STATUSES)
    options = http.get("/api/admin/options").json()
    assert options["statuses"] == list(PARTICIPANT_STATUSES)
    assert {"full", "unsupported"} <= set(options["statuses"])
    assert options["roles"] == ["viewer", "editor", "owner"]
