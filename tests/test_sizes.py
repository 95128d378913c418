"""How much a request may carry and an answer may return, over real HTTP on both databases.

Bodies over their route's limit are refused with 413 from what arrived so
far (the rest is never read); fields have maximum lengths; the monitor
lists a page of participants however many there are.
"""

from __future__ import annotations

import json
import socket

from sqlalchemy import func, select

from server.api.limits import ADMIN_BODY, PARTICIPANT_BODY
from server.store.db import make_engine, reader_factory
from server.store.models import Event, Participant, QuestionResponse, Study, Trial
from tests.conftest import ADMIN_PASSWORD
from tests.participant_client import Walker, rid
from tests.studies import open_now

PASSWORD = ADMIN_PASSWORD  # the admin fixture's (conftest)


def _counts(url: str) -> tuple[int, ...]:
    engine = make_engine(url)
    try:
        with reader_factory(engine)() as s:
            return tuple(
                s.scalar(select(func.count()).select_from(m))
                for m in (Study, Participant, Trial, QuestionResponse, Event)
            )
    finally:
        engine.dispose()


def _raw(base: str, head: str, body_part: bytes) -> bytes:
    """Send a request's head and only the first part of its body; return what comes back."""
    host, port = base.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=30) as sock:
        sock.sendall(head.encode() + body_part)
        answer = b""
        while chunk := sock.recv(65536):  # a refusal closes the connection after it
            answer += chunk
        return answer


def _status(answer: bytes) -> int:
    return int(answer.split(b" ", 2)[1])


def _head(path: str, length: int | None, token: str | None = None) -> str:
    lines = [f"POST {path} HTTP/1.1", "Host: test", "Content-Type: application/json"]
    lines.append(f"Content-Length: {length}" if length else "Transfer-Encoding: chunked")
    if token:
        lines.append(f"Authorization: Bearer {token}")
    return "\r\n".join(lines) + "\r\n\r\n"


def test_oversized_bodies_get_413_before_they_are_read_and_nothing_is_stored(admin, live):
    w = Walker(admin, "demo", PROLIFIC_PID="small")
    token = admin.headers["authorization"].removeprefix("Bearer ")
    before = _counts(live.db_url)
    # Declared lengths over the limit: answered from the head, the body never sent in full.
    for path, length, auth in [
        ("/api/studies/demo/start", 20_000_000, None),
        (f"/api/p/{w.token}/consent", PARTICIPANT_BODY + 1, None),
        ("/api/admin/studies", 20_000_000, None),  # before its 401, too
        ("/api/admin/studies", ADMIN_BODY + 1, token),
    ]:
        answer = _raw(live.url, _head(path, length, auth), b'{"params": {"PROLIFIC_PID": "')
        assert _status(answer) == 413, (path, answer[:200])
        assert b"larger than this route takes" in answer
    # Chunked, without a length: refused once what arrived passes the limit.
    chunk = b"x" * 8192
    chunked = (b"%x\r\n" % len(chunk) + chunk + b"\r\n") * (PARTICIPANT_BODY // 8192 + 2)
    answer = _raw(live.url, _head("/api/studies/demo/start", None), chunked)
    assert _status(answer) == 413
    # Through an ordinary client too, with a body that would otherwise be valid.
    big = {"params": {"PROLIFIC_PID": "p", "note": "x" * PARTICIPANT_BODY}}
    assert admin.post("/api/studies/demo/start", json=big).status_code == 413
    config = {"name": "huge", "consent": "x" * ADMIN_BODY}
    assert admin.post("/api/admin/studies", json=config).status_code == 413
    assert _counts(live.db_url) == before
    # Under the limits, the same routes work.
    assert w.post("consent", {"request_id": rid(), "agree": True}).status_code == 200


def test_start_parameters_and_recruitment_ids_have_a_maximum_length(http, live):
    before = _counts(live.db_url)
    long_id = "p" * 101
    refused = [
        http.post("/api/studies/demo/start", json={"params": {"PROLIFIC_PID": long_id}}),
        http.post("/api/studies/demo/start", json={"params": {"workerId": long_id}}),
        http.post("/api/studies/demo/start", json={"params": {"k" * 65: "v"}}),
        http.post("/api/studies/demo/start", json={"params": {f"k{i}": "v" for i in range(21)}}),
        http.get("/s/demo", params={"PROLIFIC_PID": long_id}, follow_redirects=False),
    ]
    for r in refused:
        assert r.status_code == 422, r.text
        assert r.json()["errors"][0]["field"].startswith("params")
    assert _counts(live.db_url) == before
    ok = Walker(http, "demo", PROLIFIC_PID="p" * 100)
    with reader_factory(make_engine(live.db_url))() as s:
        stored = s.scalar(select(Participant.external_id).where(Participant.token == ok.token))
    assert stored == "prolific:" + "p" * 100


def test_a_studys_texts_have_a_maximum_and_its_redirect_is_a_web_address(admin, live):
    base = {"name": "texts", "trials_per_setting": 1}
    question = {"id": "q", "text": "?", "options": ["a", "b"], "answer": "a"}
    cases = [
        ({"consent": "x" * 20_001}, "consent"),
        ({"title": "x" * 201}, "title"),
        ({"questions": [{**question, "text": "x" * 2001}]}, "questions.0.text"),
        ({"questions": [{**question, "options": ["a", "b" * 501]}]}, "questions.0.options.1"),
        ({"completed": {"redirect_url": "javascript:alert(document.cookie)"}},
         "completed.redirect_url"),
        ({"screened_out": {"redirect_url": "data:text/html,hi"}}, "screened_out.redirect_url"),
        ({"completed": {"redirect_url": "https:nothing"}}, "completed.redirect_url"),
        ({"completed": {"code": "c" * 101}}, "completed.code"),
    ]  # fmt: skip
    for fields, field in cases:
        r = admin.post("/api/admin/studies", json={**base, **fields})
        assert r.status_code == 422, (field, r.text)
        assert field in {e["field"] for e in r.json()["errors"]}, r.json()
    ftp = {**base, "completed": {"redirect_url": "ftp://example.org/done"}}
    assert "http:// or https://" in admin.post("/api/admin/studies", json=ftp).json()["detail"]
    good = {
        **base,
        "consent": "x" * 20_000,
        "completed": {"redirect_url": "https://app.prolific.com/submissions/complete?cc=C1"},
    }
    assert admin.post("/api/admin/studies", json=good).status_code == 201


def test_the_monitor_lists_a_page_of_participants_and_counts_everyone(admin, live):
    admin.post("/api/admin/studies", json={"name": "paged", "trials_per_setting": 1})
    open_now(live.db_url, "paged")
    walkers = [Walker(admin, "paged", PROLIFIC_PID=f"w{i}") for i in range(7)]
    walkers[0].consent()

    def page(**params: int) -> dict:
        r = admin.get("/api/admin/studies/paged/monitor", params=params)
        assert r.status_code == 200, r.text
        return r.json()

    first, second, last = page(limit=3), page(offset=3, limit=3), page(offset=6, limit=3)
    assert [[p["arrival"] for p in m["people"]] for m in (first, second, last)] == [
        [0, 1, 2], [3, 4, 5], [6],
    ]  # fmt: skip
    for m in (first, second, last):
        assert m["participants"] == m["page"]["total"] == 7
        assert m["by_status"]["started"] == 6 and m["by_status"]["consented"] == 1
    assert first["people"][0]["external_id"] == "prolific:w0"
    assert page(offset=7, limit=3)["people"] == []
    assert len(page()["people"]) == 7 and page()["page"]["limit"] == 100
    for bad in ({"limit": 501}, {"limit": 0}, {"offset": -1}):
        assert admin.get("/api/admin/studies/paged/monitor", params=bad).status_code == 422
    assert json.dumps(page(limit=1)).count("prolific:") == 1  # one person's data, not seven
