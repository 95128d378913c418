"""What answers give away, over real HTTP on both databases: which usernames exist, formulas
in a spreadsheet, copies in caches, the server's process ids."""

from __future__ import annotations

import csv
import hashlib
import io
import os

from analysis.load import from_csv, trials
from server.store.exports import COLUMNS, FORMULA_STARTS
from tests.conftest import ADMIN_PASSWORD
from tests.participant_client import Walker
from tests.studies import open_now

PASSWORD = ADMIN_PASSWORD  # the admin fixture's (conftest)


def test_signing_in_as_an_unknown_user_costs_the_same_scrypt_as_a_known_one(admin, monkeypatch):
    hashed = []
    real = hashlib.scrypt

    def counted(password: bytes, **cost: int) -> bytes:
        hashed.append({k: cost[k] for k in ("n", "r", "p", "dklen")})
        return real(password, **cost)

    monkeypatch.setattr(hashlib, "scrypt", counted)
    known = admin.post("/api/admin/token", json={"username": "ada", "password": "not it"})
    unknown = admin.post("/api/admin/token", json={"username": "bo", "password": "not it"})
    assert known.status_code == unknown.status_code == 401
    assert known.json() == unknown.json() == {"detail": "wrong username or password"}
    # One hash of the same cost each: the answer's time does not say whether "bo" exists.
    assert len(hashed) == 2 and hashed[0] == hashed[1] and hashed[0]["n"] >= 2**14


FORMULAS = ['=HYPERLINK("http://x.example")', "@SUM(1+1)"]


def test_csv_cells_a_spreadsheet_would_run_are_guarded_and_read_back_exactly(admin, live, tmp_path):
    study = {
        "name": "sheet", "settings": ["highway"], "trials_per_setting": 1,
        "conditions": [{"name": n} for n in FORMULAS],
        "questions": [{"id": "q", "text": "?", "options": ["+1 point", "-1 point"],
                       "answer": "+1 point"}],
    }  # fmt: skip
    assert admin.post("/api/admin/studies", json=study).status_code == 201
    open_now(live.db_url, "sheet")
    for pid in ("-5", "\tTab"):
        w = Walker(admin, "sheet", PROLIFIC_PID=pid)
        w.qualify()
        w.finish()
    for table in ("long", "wide", "questions", "events"):
        text = admin.get(f"/api/admin/studies/sheet/export/{table}?ids=raw").text
        header, *rows = list(csv.reader(io.StringIO(text)))
        kinds = dict(c[:2] for c in COLUMNS[table])
        for row in rows:
            for name, value in zip(header, row, strict=True):
                if kinds[name] in ("string", "json"):
                    assert not value.startswith(FORMULA_STARTS[:-1]), (table, name, value)
                elif kinds[name] in ("number", "integer") and value:
                    float(value)  # numbers are never guarded: a negative one stays a number
        assert len(rows) >= 2
    long = admin.get("/api/admin/studies/sheet/export/long").text
    assert "'=HYPERLINK" in long and "'@SUM" in long and "prolific:" not in long
    raw = admin.get("/api/admin/studies/sheet/export/long?ids=raw").text
    assert "prolific:-5" in raw
    questions = admin.get("/api/admin/studies/sheet/export/questions").text
    assert ",'+1 point," in questions
    # The analysis reads the guarded CSV back to exactly what the database holds.
    path = tmp_path / "long.csv"
    path.write_text(long)
    back, db = from_csv(path), trials(live.db_url, "sheet")
    assert set(back.condition) == set(db.condition) == set(FORMULAS)
    assert back.equals(db)
    (tmp_path / "raw.csv").write_text(raw)
    assert set(from_csv(tmp_path / "raw.csv").external_id) == {"prolific:-5", "prolific:\tTab"}
    # JSON is for programs: nothing is changed there.
    as_json = admin.get("/api/admin/studies/sheet/export/long?format=json").json()
    assert {r["condition"] for r in as_json} == set(FORMULAS)


def test_no_cache_keeps_a_copy_of_participants_or_experimenters_data(admin):
    w = Walker(admin, "demo", PROLIFIC_PID="cached")
    private = [
        admin.get("/api/admin/studies"),
        admin.get("/api/admin/studies/demo/monitor"),
        admin.get("/api/admin/studies/demo/export/long"),
        admin.get("/api/admin/studies/demo/export/events?format=json"),
        admin.post("/api/admin/token", json={"username": "ada", "password": "wrong!"}),
        admin.get("/api/admin/options", headers={"authorization": "Bearer nope"}),
        admin.get(f"/api/p/{w.token}"),
        admin.post("/api/studies/demo/start", json={"params": {}}),
    ]
    for r in private:
        assert r.headers["cache-control"] == "no-store", (r.request.url, r.status_code)
    assert admin.get("/static/js/api.js").headers["cache-control"] == "no-cache"
    assert "no-store" not in admin.get("/api/scenarios/highway").headers.get("cache-control", "")


def test_responses_name_the_worker_without_its_process_id(http):
    answers = [http.get(path) for path in ("/healthz", "/", "/api/scenarios/highway")]
    pid = str(os.getpid())  # the test server runs in this process
    workers = {r.headers["x-worker"] for r in answers}
    assert len(workers) == 1 and pid not in workers
    for r in answers:
        assert all(pid != value for value in r.headers.values())
