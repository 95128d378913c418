"""The experimenter side over real HTTP: auth on every route, studies, monitoring, exports, bots."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import httpx
import pandas as pd
import pytest
from sqlalchemy import func, select, update

from bench.served import STARTUP_S
from server.bots import free_port, run_bots, spawn_server, wait_until_up
from server.store.db import make_engine, session_factory, transaction
from server.store.exports import pseudonym, unguard
from server.store.models import Condition, Participant, QuestionResponse, Study, Trial
from tests.conftest import ADMIN_PASSWORD, LiveServer
from tests.participant_client import Walker
from tests.studies import OWN_CODES

PASSWORD = ADMIN_PASSWORD  # the admin fixture's (conftest)


def _sessions(url):
    return session_factory(make_engine(url))


SMALL = {
    "name": "small", "trials_per_setting": 1, "conditions": [{"name": "a"}, {"name": "b"}],
    **OWN_CODES,
}  # fmt: skip


def _create_and_open(admin: httpx.Client) -> None:
    assert admin.post("/api/admin/studies", json=SMALL).status_code == 201
    opened = admin.post("/api/admin/studies/small/state", json={"state": "open"})
    assert opened.status_code == 200, opened.text


def test_every_experimenter_route_refuses_anonymous_wrong_and_participant_tokens(http, live):
    participant = Walker(http, "demo", PROLIFIC_PID="nosy").token
    # Every experimenter route the app publishes (its OpenAPI description lists them all).
    paths = {p: ops for p, ops in live.app.openapi()["paths"].items() if p.startswith("/api/admin")}
    assert len(paths) >= 8
    tokens = [None, "nope", participant]
    checked = 0
    for path, ops in paths.items():
        if path == "/api/admin/token":
            continue
        url = path.format(name="demo", pid=1, table="long", action="exclude", username="ada")
        for method in ops:
            for token in tokens:
                headers = {"authorization": f"Bearer {token}"} if token else {}
                r = http.request(method.upper(), url, headers=headers, json={})
                assert r.status_code in (401, 403), (method, path, token, r.status_code)
                assert r.json()["detail"]
                checked += 1
            basic = http.request(method.upper(), url, headers={"authorization": "Basic YWRhOnB3"})
            assert basic.status_code == 401
    assert checked >= 27  # 9 routes x 3 kinds of token
    bad = http.post("/api/admin/token", json={"username": "ada", "password": "wrong password"})
    assert bad.status_code == 401


def test_study_crud_versioning_and_states(admin, live):
    r = admin.post("/api/admin/studies", json=SMALL)
    assert r.status_code == 201 and r.json()["version"] == 1
    assert admin.post("/api/admin/studies", json=SMALL).status_code == 422  # exists already
    assert {s["name"] for s in admin.get("/api/admin/studies").json()} == {
        "demo",
        "demo-driving",
        "demo-drone",
        "small",
    }
    # Before anyone starts, an update replaces version 1.
    r = admin.put("/api/admin/studies/small", json={**SMALL, "trials_per_setting": 2})
    assert r.json()["version"] == 1 and r.json()["config"]["trials_per_setting"] == 2
    assert admin.post("/api/admin/studies/small/state", json={"state": "open"}).status_code == 200
    w = Walker(admin, "small", PROLIFIC_PID="first")
    # Afterwards it becomes version 2; the first participant keeps version 1's schedule.
    r = admin.put("/api/admin/studies/small", json={**SMALL, "trials_per_setting": 3})
    assert r.json()["version"] == 2
    later = Walker(admin, "small", PROLIFIC_PID="second")
    assert (w.state["trials"], later.state["trials"]) == (6, 9)
    for state in ("paused", "closed", "open"):
        assert (
            admin.post("/api/admin/studies/small/state", json={"state": state}).json()["state"]
            == state
        )
        if state == "paused":
            refused = admin.post("/api/studies/small/start", json={"params": {}})
            assert refused.status_code == 403 and "paused" in refused.json()["detail"]
    links = admin.get("/api/admin/studies/small/links").json()
    assert "PROLIFIC_PID={{%PROLIFIC_PID%}}" in links["prolific"]
    preview_params = dict(httpx.URL(links["preview"]).params)
    assert admin.get(links["preview"].removeprefix(live.url)).status_code == 200  # its page
    preview = admin.post("/api/studies/small/start", json={"params": preview_params})
    assert preview.status_code == 200  # the page's POST: a preview, in any state
    assert (
        admin.get("/api/admin/studies/small/monitor").json()["participants"] == 2
    )  # preview not counted


def test_a_configuration_with_errors_is_refused_with_every_error_named(admin):
    bad = {
        "name": "bad name",
        "settings": ["moon"],
        "trials_per_setting": -1,
        "conditions": [{"name": "x", "planner": "magic"}],
        "extra": 1,
    }
    r = admin.post("/api/admin/studies", json=bad)
    assert r.status_code == 422
    fields = {e["field"] for e in r.json()["errors"]}
    assert fields == {"name", "settings", "trials_per_setting", "conditions.0.planner", "extra"}
    assert "unknown planner 'magic'" in r.json()["detail"]
    assert admin.get("/api/admin/studies/bad name").status_code == 404


def test_monitoring_matches_the_database_and_exclusions_reach_the_exports(admin, live):
    _create_and_open(admin)
    result = run_bots(
        live.url,
        "small",
        n=4,
        concurrency=2,
        policy="random",
        token=admin.headers["authorization"][7:],
    )
    assert result["errors"] == 0 and result["completed"] == 4 and result["trials"] == 12
    half = Walker(admin, "small", PROLIFIC_PID="halfway")
    half.qualify()
    half.trial()
    m = admin.get("/api/admin/studies/small/monitor").json()
    with _sessions(live.db_url)() as s:
        study_id = s.scalar(
            select(Participant.study_id).where(Participant.external_id == "prolific:halfway")
        )
        rows = s.scalars(select(Participant).where(Participant.study_id == study_id)).all()
        assert m["participants"] == len(rows) == 5
        for status in ("completed", "in-progress"):
            assert m["by_status"][status] == sum(p.status == status for p in rows)
        assert sum(sum(v.values()) for v in m["by_condition"].values()) == 5
        n_trials = s.scalar(
            select(func.count())
            .select_from(Trial)
            .join(Participant)
            .where(Participant.study_id == study_id)
        )
        assert sum(p["trials_done"] for p in m["people"]) == n_trials == 13
    target = m["people"][0]["id"]
    r = admin.post(
        f"/api/admin/studies/small/participants/{target}/exclude",
        json={"reason": "failed attention check"},
    )
    assert r.json()["excluded"] is True
    assert (
        admin.post(
            f"/api/admin/studies/small/participants/{target}/exclude", json={"reason": " "}
        ).status_code
        == 422
    )
    long = pd.read_csv(io.StringIO(admin.get("/api/admin/studies/small/export/long").text))
    assert set(long.loc[long.participant == target, "excluded"]) == {1}
    assert set(long.loc[long.participant != target, "excluded"]) == {0}
    events = admin.get("/api/admin/studies/small/export/events?format=json").json()
    assert any(
        e["kind"] == "excluded" and json.loads(e["data"])["reason"] == "failed attention check"
        for e in events
    )
    admin.post(
        f"/api/admin/studies/small/participants/{target}/include", json={"reason": "checked again"}
    )
    assert admin.get("/api/admin/studies/small/monitor").json()["excluded"] == 0


def _typed(frame: pd.DataFrame, codebook: pd.DataFrame, table: str) -> pd.DataFrame:
    """Read a CSV export back with the codebook's column types."""
    kinds = dict(codebook.loc[codebook.table == table, ["column", "type"]].values)
    for column in frame.columns:
        kind = kinds[column]  # every exported column is in the codebook
        if kind == "integer":
            frame[column] = frame[column].astype("Int64")
        elif kind == "number":
            frame[column] = frame[column].astype(float)
        elif kind == "datetime":
            frame[column] = pd.to_datetime(frame[column], format="ISO8601")
        else:
            frame[column] = frame[column].map(unguard, na_action="ignore").astype("string")
    return frame


def _at(ts) -> pd.Timestamp:  # type: ignore[no-untyped-def]
    return pd.Timestamp(ts)


def test_every_exported_value_is_the_database_rows_read_with_the_codebooks_types(
    admin, live, tmp_path
):
    _create_and_open(admin)
    result = run_bots(live.url, "small", n=4, concurrency=2, policy="random", seed=3)
    assert result["errors"] == 0 and result["completed"] == 4
    out = tmp_path / "exports"
    cli = subprocess.run(
        [sys.executable, "-m", "server.cli", "export", "--db", live.db_url, "--study", "small",
         "--table", "all", "--out", str(out)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert "small-long.csv" in cli.stdout
    codebook = pd.read_csv(out / "small-codebook.csv")
    long = _typed(pd.read_csv(out / "small-long.csv", dtype=str), codebook, "long")
    wide = _typed(pd.read_csv(out / "small-wide.csv", dtype=str), codebook, "wide")
    answers = _typed(pd.read_csv(out / "small-questions.csv", dtype=str), codebook, "questions")
    with _sessions(live.db_url)() as s:
        people = {p.id: p for p in s.scalars(select(Participant))}
        conditions = {c.id: c.name for c in s.scalars(select(Condition))}
        rows = s.scalars(select(Trial).order_by(Trial.participant_id, Trial.index)).all()
        responses = s.scalars(select(QuestionResponse).order_by(QuestionResponse.id)).all()
        key = s.scalar(select(Study.pseudonym_key).where(Study.name == "small"))
    small = {pid for pid, p in people.items() if p.external_id.startswith("prolific:bot-")}
    rows = [t for t in rows if t.participant_id in small]
    assert {t.choice for t in rows} == {"yield", "pass"}  # mixed choices
    # Long: one row per stored trial, each value the row's own.
    assert len(long) == len(rows) == 12
    by_key = {(t.participant_id, t.index): t for t in rows}
    for r in long.itertuples(index=False):
        t, p = by_key[(r.participant, r.trial)], people[r.participant]
        o = t.outcome
        # Recruitment ids leave as the study's pseudonyms (raw only on an owner's request).
        assert (r.external_id, r.condition, r.study_version, r.excluded) == (
            pseudonym(key, p.external_id), t.condition, p.study_version,
            int(p.excluded))  # fmt: skip
        assert (r.setting, r.interaction, r.choice, r.passed) == (
            t.setting, t.interaction, t.choice, int(t.choice == "pass"))  # fmt: skip
        assert (r.reaction_ms, r.points, r.running_score, r.seed) == (
            t.reaction_ms, t.points, t.running_score, t.seed)  # fmt: skip
        assert (r.lane_progress_m, r.lane_progress_px, r.min_distance_m, r.robot_reversed_s) == (
            o["lane_progress_m"], o["lane_progress_px"], o["min_distance_m"],
            o["robot_reversed_s"])  # fmt: skip
        assert (r.collision, r.first, r.complete) == (int(o["collision"]), o["first"], 1)
        assert r.answered_at == _at(t.answered_at)
    # Wide: one row per participant, its summaries worked out from the trials.
    assert sorted(wide.participant) == sorted(small)
    for r in wide.itertuples(index=False):
        p, mine = people[r.participant], [t for t in rows if t.participant_id == r.participant]
        assert (r.external_id, r.condition, r.status, r.score) == (
            pseudonym(key, p.external_id), conditions[p.condition_id], p.status,
            p.score)  # fmt: skip
        assert r.trials_done == len(mine) == 3
        assert r.pass_rate == pytest.approx(sum(t.choice == "pass" for t in mine) / 3)
        assert r.mean_reaction_ms == pytest.approx(sum(t.reaction_ms for t in mine) / 3)
        assert (r.started_at, r.last_seen) == (_at(p.created_at), _at(p.last_seen))
    assert sorted(wide.pass_rate.unique()) != [1.0]
    # Questions: every stored answer.
    mine = [q for q in responses if q.participant_id in small]
    assert len(answers) == len(mine) > 0
    for r, q in zip(answers.itertuples(index=False), mine, strict=True):
        assert (r.participant, r.question, r.attempt, r.answer, r.correct) == (
            q.participant_id, q.question, q.attempt, q.answer, int(q.correct))  # fmt: skip
        assert r.answered_at == _at(q.created_at)
    # The API streams the same rows as the CLI writes, and JSON carries the same values.
    api_long = pd.read_csv(
        io.StringIO(admin.get("/api/admin/studies/small/export/long").text), dtype=str
    )
    assert api_long.equals(pd.read_csv(out / "small-long.csv", dtype=str))
    as_json = admin.get("/api/admin/studies/small/export/long?format=json").json()
    assert [(j["participant"], j["trial"], j["choice"], j["points"]) for j in as_json] == [
        (r.participant, r.trial, r.choice, r.points) for r in long.itertuples(index=False)
    ]
    assert admin.get("/api/admin/studies/small/export/nothing").status_code == 422


def test_influence_bots_cli_completes_participants_on_a_live_server(live):
    with transaction(_sessions(live.db_url)) as s:
        from server.study.config import StudyConfig
        from tests.studies import create_open_study

        create_open_study(s, StudyConfig(name="bots", trials_per_setting=1))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "server.cli",
            "bots",
            "--url",
            live.url,
            "--study",
            "bots",
            "--n",
            "5",
            "--concurrency",
            "3",
            "--policy",
            "random",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    result = json.loads(r.stdout)
    assert r.returncode == 0, r.stderr
    assert result["started"] == result["completed"] == 5 and result["errors"] == 0
    assert result["trials"] == 15 and result["p50_ms"] > 0 and result["p99_ms"] >= result["p50_ms"]


def test_replay_reports_no_difference_after_a_bot_run_and_catches_an_altered_outcome(live):
    with transaction(_sessions(live.db_url)) as s:
        from server.study.config import StudyConfig
        from tests.studies import create_open_study

        create_open_study(s, StudyConfig(name="rep", trials_per_setting=1))
    assert run_bots(live.url, "rep", n=2, concurrency=2)["errors"] == 0

    def replay():
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "server.cli",
                "replay",
                "--db",
                live.db_url,
                "--study",
                "rep",
                "--json",
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        return r.returncode, json.loads(r.stdout)

    code, clean = replay()
    assert code == 0 and clean["checked"] == 6 and clean["differences"] == []
    with transaction(_sessions(live.db_url)) as s:
        t = s.scalars(select(Trial).order_by(Trial.id)).all()[4]
        s.execute(update(Trial).where(Trial.id == t.id).values(points=t.points + 1.0))
    code, dirty = replay()
    assert code == 1 and dirty["differences"] == [
        {"participant": t.participant_id, "trial": t.index, "kind": "online", "fields": ["points"]}
    ]


def test_two_workers_on_postgresql_serve_one_participant_identically(db_url):
    if db_url.startswith("sqlite"):
        refused = subprocess.run(
            [sys.executable, "-m", "server.cli", "serve", "--db", db_url, "--workers", "2"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert refused.returncode == 2 and "needs PostgreSQL" in refused.stderr
        return
    port = free_port()
    server = spawn_server(db_url, port, workers=2)
    try:
        url = f"http://127.0.0.1:{port}"
        wait_until_up(url, timeout=STARTUP_S)
        with transaction(_sessions(db_url)) as s:
            from server.study.config import StudyConfig
            from tests.studies import create_open_study

            create_open_study(s, StudyConfig(name="multi", trials_per_setting=1, seed=3))
            create_open_study(s, StudyConfig(name="single", trials_per_setting=1, seed=3))
        workers = set()
        # A fresh connection per request, so the kernel spreads them over both processes.
        transport = httpx.HTTPTransport(limits=httpx.Limits(max_keepalive_connections=0))
        with httpx.Client(
            base_url=url,
            transport=transport,
            timeout=60,
            event_hooks={"response": [lambda r: workers.add(r.headers["x-worker"])]},
        ) as http:
            multi = Walker(http, "multi")
            multi.qualify()
            multi.finish()
        assert len(workers) == 2, workers
    finally:
        server.terminate()
        server.wait(timeout=30)
    with LiveServer(db_url) as one, httpx.Client(base_url=one.url, timeout=60) as http:
        single = Walker(http, "single")
        single.qualify()
        single.finish()
    assert [o["frames"] for o in multi.outcomes] == [o["frames"] for o in single.outcomes]
    assert [o["running_score"] for o in multi.outcomes] == [
        o["running_score"] for o in single.outcomes
    ]


def test_responses_carry_the_security_headers(http):
    r = http.get("/")
    csp = r.headers["content-security-policy"]
    assert "default-src 'self'" in csp and "script-src 'self'" in csp and "unsafe-inline" not in csp
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["x-frame-options"] == "DENY"
    assert http.get("/docs").status_code == 404  # Swagger UI would load a CDN's scripts


def test_study_management_from_the_command_line(tmp_path):
    db = f"sqlite:///{tmp_path / 'cli.db'}"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"name": "x", "settings": ["moon"], "trials_per_setting": 0}))
    good = tmp_path / "good.json"
    good.write_text(json.dumps(SMALL))

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "server.cli", *args, "--db", db], capture_output=True, text=True
        )

    refused = cli("study", "create", "--config", str(bad))
    assert refused.returncode == 2
    assert "error: settings: unknown setting(s) moon" in refused.stderr
    assert "error: trials_per_setting:" in refused.stderr
    assert json.loads(cli("study", "create", "--config", str(good)).stdout)["state"] == "draft"
    assert json.loads(cli("study", "open", "small").stdout)["state"] == "open"
    assert json.loads(cli("study", "pause", "small").stdout)["state"] == "paused"
    assert "small" in cli("study", "list").stdout
    missing = cli("study", "show", "nope")
    assert missing.returncode == 2 and "no study named 'nope'" in missing.stderr
    made = subprocess.run(
        [
            sys.executable,
            "-m",
            "server.cli",
            "admin",
            "create",
            "--db",
            db,
            "--username",
            "bo",
            "--password-stdin",
        ],
        input="a long enough password\n",
        capture_output=True,
        text=True,
    )
    assert made.returncode == 0 and "created" in made.stdout


def test_analysis_loads_the_same_tidy_frame_from_the_database_and_from_a_csv(admin, live, tmp_path):
    from analysis.load import from_csv, trials

    _create_and_open(admin)
    assert run_bots(live.url, "small", n=2, concurrency=2, policy="random")["errors"] == 0
    path = tmp_path / "long.csv"
    path.write_text(admin.get("/api/admin/studies/small/export/long").text)
    db, csv_frame = trials(live.db_url, "small"), from_csv(path)
    pd.testing.assert_frame_equal(db, csv_frame)
    assert (
        len(db) == 6
        and str(db.passed.dtype) == "Int64"
        and str(db.lane_progress_m.dtype) == "float64"
    )
    assert set(db.setting) == {"highway", "intersection", "roundabout"}
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="is not a long export"):
        from_csv(tmp_path / "other.csv")
