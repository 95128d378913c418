"""Who may do what, over real HTTP: roles per study on every admin route, tokens that end
and can be revoked, hashed tokens, the sign-in limit, collaborators and the audit log."""

from __future__ import annotations

import json
import subprocess
import sys
from datetime import timedelta

import httpx
import pytest
from sqlalchemy import select, text

from server.clock import ManualClock
from server.settings import Settings
from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from server.store.models import Base
from tests.conftest import LiveServer
from tests.participant_client import Walker
from tests.studies import OWN_CODES

PASSWORD = "correct horse battery"
PEOPLE = {"root": True, "olive": False, "ed": False, "vi": False, "nob": False}
RANK = ["anyone-signed-in", "viewer", "editor", "owner", "admin"]
ROLE_OF = {"nob": 0, "vi": 1, "ed": 2, "olive": 3, "root": 4}

# The least each admin route needs. A route missing here fails the test: every new
# route must say who may call it.
NEEDS = {
    ("post", "/api/admin/sign-out"): "anyone-signed-in",
    ("get", "/api/admin/me"): "anyone-signed-in",
    ("get", "/api/admin/options"): "anyone-signed-in",
    ("get", "/api/admin/studies"): "anyone-signed-in",
    ("post", "/api/admin/password"): "anyone-signed-in",
    ("get", "/api/admin/accounts"): "admin",
    ("post", "/api/admin/accounts"): "admin",
    ("post", "/api/admin/accounts/{username}/reset"): "admin",
    ("put", "/api/admin/accounts/{username}/disabled"): "admin",
    ("get", "/api/admin/audit"): "admin",
    ("post", "/api/admin/studies"): "admin",
    ("get", "/api/admin/studies/{name}"): "viewer",
    ("get", "/api/admin/studies/{name}/links"): "viewer",
    ("get", "/api/admin/studies/{name}/monitor"): "viewer",
    ("get", "/api/admin/studies/{name}/export/{table}"): "viewer",
    ("put", "/api/admin/studies/{name}"): "editor",
    ("post", "/api/admin/studies/{name}/state"): "editor",
    ("post", "/api/admin/studies/{name}/participants/{pid}/{action}"): "editor",
    ("get", "/api/admin/studies/{name}/participants/{pid}/tracker"): "editor",
    ("get", "/api/admin/studies/{name}/collaborators"): "owner",
    ("put", "/api/admin/studies/{name}/collaborators/{username}"): "owner",
    ("delete", "/api/admin/studies/{name}/collaborators/{username}"): "owner",
    ("get", "/api/admin/studies/{name}/audit"): "owner",
    ("post", "/api/admin/studies/{name}/participants/delete"): "owner",
}


def _accounts(db_url: str) -> None:
    engine = make_engine(db_url)
    with transaction(session_factory(engine)) as s:
        for name, admin in PEOPLE.items():
            create_experimenter(s, name, PASSWORD, admin=admin)
    engine.dispose()


def _sign_in(http: httpx.Client, name: str, **headers: str) -> httpx.Response:
    return http.post(
        "/api/admin/token", json={"username": name, "password": PASSWORD}, headers=headers
    )


def _bearer(token: str) -> dict[str, str]:
    return {"authorization": f"Bearer {token}"}


def test_every_admin_route_allows_exactly_the_roles_that_may_call_it(live, http):
    _accounts(live.db_url)
    tokens = {name: _sign_in(http, name).json()["token"] for name in PEOPLE}
    root = _bearer(tokens["root"])
    for name, role in (("olive", "owner"), ("ed", "editor"), ("vi", "viewer")):
        r = http.put(f"/api/admin/studies/demo/collaborators/{name}", json={"role": role},
                     headers=root)  # fmt: skip
        assert r.status_code == 200, r.text
    Walker(http, "demo", PROLIFIC_PID="matrix")
    pid = http.get("/api/admin/studies/demo/monitor", headers=root).json()["people"][0]["id"]

    paths = live.app.openapi()["paths"]
    routes = {
        (method, path)
        for path, ops in paths.items()
        if path.startswith("/api/admin") and path != "/api/admin/token"
        for method in ops
    }
    assert routes == set(NEEDS)
    checked = 0
    for (method, path), needs in sorted(NEEDS.items()):
        url = path.format(name="demo", pid=pid, table="long", action="exclude", username="nob")
        for person, rank in ROLE_OF.items():
            token = tokens[person]
            if path.endswith("/sign-out"):  # revokes the token it comes with: a spare one
                token = _sign_in(http, person).json()["token"]
            # An empty body: a caller who may is stopped by validation (422) and changes nothing.
            r = http.request(method.upper(), url, headers=_bearer(token), json={})
            if rank >= RANK.index(needs):
                assert r.status_code not in (401, 403), (method, path, person, r.text)
            else:
                assert r.status_code == 403, (method, path, person, r.status_code)
                assert r.json()["detail"]
            checked += 1
    assert checked == len(NEEDS) * len(PEOPLE)

    # Raw recruitment ids are an owner's; everyone who may export gets pseudonyms.
    for person, rank in ROLE_OF.items():
        r = http.get("/api/admin/studies/demo/export/long?ids=raw", headers=_bearer(tokens[person]))
        assert r.status_code == (200 if rank >= 3 else 403), person
    # Listing studies shows the ones a person has a role in; an admin sees every one.
    seen = {
        person: sorted(s["name"] for s in http.get(
            "/api/admin/studies", headers=_bearer(tokens[person])).json())
        for person in PEOPLE
    }  # fmt: skip
    assert seen["root"] == ["demo", "demo-driving", "demo-drone"]
    assert seen["olive"] == seen["ed"] == seen["vi"] == ["demo"]
    assert seen["nob"] == []
    # A study nobody gave you a role in answers the same as one that does not exist.
    for study in ("demo-drone", "no-such-study"):
        r = http.get(f"/api/admin/studies/{study}", headers=_bearer(tokens["olive"]))
        assert r.status_code == 403 and "no role" in r.json()["detail"]


def test_a_token_stops_working_when_it_expires_and_the_next_sign_in_works(db_url):
    clock = ManualClock()
    settings = Settings(db=db_url, token_hours=2)
    with LiveServer(db_url, clock=clock, settings=settings) as live:
        _accounts(db_url)
        with httpx.Client(base_url=live.url, timeout=60) as http:
            signed = _sign_in(http, "olive").json()
            token = signed["token"]
            assert signed["expires_at"] == (clock.now() + timedelta(hours=2)).isoformat()
            assert http.get("/api/admin/me", headers=_bearer(token)).json()["username"] == "olive"
            clock.advance(2 * 3600 - 1)
            assert http.get("/api/admin/me", headers=_bearer(token)).status_code == 200
            clock.advance(1)
            r = http.get("/api/admin/me", headers=_bearer(token))
            assert r.status_code == 401 and "expired" in r.json()["detail"]
            fresh = _sign_in(http, "olive").json()["token"]
            assert http.get("/api/admin/me", headers=_bearer(fresh)).status_code == 200


def test_signing_out_revokes_the_token_and_only_that_one(live, http):
    _accounts(live.db_url)
    first = _sign_in(http, "olive").json()["token"]
    second = _sign_in(http, "olive").json()["token"]
    assert http.post("/api/admin/sign-out", headers=_bearer(first)).json() == {"revoked": True}
    r = http.get("/api/admin/me", headers=_bearer(first))
    assert r.status_code == 401 and "revoked" in r.json()["detail"]
    assert http.get("/api/admin/me", headers=_bearer(second)).status_code == 200
    # The command line revokes every token of an account (a lost laptop).
    out = subprocess.run(
        [sys.executable, "-m", "server.cli", "admin", "revoke", "--db", live.db_url,
         "--username", "olive"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert "revoked 1 token(s)" in out
    assert http.get("/api/admin/me", headers=_bearer(second)).status_code == 401


def test_a_database_dump_holds_no_token_that_signs_anyone_in(live, http):
    _accounts(live.db_url)
    token = _sign_in(http, "root").json()["token"]
    assert http.get("/api/admin/me", headers=_bearer(token)).status_code == 200
    engine = make_engine(live.db_url)
    values: list[str] = []
    with engine.connect() as conn:
        for table in Base.metadata.sorted_tables:
            for row in conn.execute(select(table)):
                values += [str(v) for v in row]
        (stored,) = conn.execute(text("SELECT token_hash FROM api_tokens")).one()
    engine.dispose()
    dump = "\n".join(values)
    assert token not in dump and token.removeprefix("exp_") not in dump
    # Nothing in the dump that looks like a token (the stored hash least of all) is one.
    candidates = {stored, "exp_" + stored} | {v for v in values if v.startswith("exp_")}
    for candidate in candidates:
        assert http.get("/api/admin/me", headers=_bearer(candidate)).status_code == 401


def test_sign_in_is_refused_after_five_failures_a_minute_until_the_window_passes(db_url):
    clock = ManualClock()
    with LiveServer(db_url, clock=clock) as live, httpx.Client(base_url=live.url) as http:
        _accounts(db_url)
        # Per account: guesses from five addresses (the proxy in front says which).
        for i in range(5):
            r = http.post("/api/admin/token", json={"username": "olive", "password": "guess"},
                          headers={"x-forwarded-for": f"10.0.0.{i}"})  # fmt: skip
            assert r.status_code == 401
            clock.advance(1)
        refused = _sign_in(http, "olive", **{"x-forwarded-for": "10.0.0.99"})
        assert refused.status_code == 429 and refused.json()["detail"].startswith("too many")
        # The oldest failure leaves the window 60 s after it was made, 55 s from now.
        assert refused.headers["retry-after"] == "55"
        clock.advance(54)
        assert _sign_in(http, "olive").status_code == 429
        clock.advance(1)
        ok = _sign_in(http, "olive")
        assert ok.status_code == 200 and ok.json()["token"].startswith("exp_")
        # Per address: five wrong names from one address, then that address must wait,
        # even with a right password, while another address signs in.
        for name in ("a", "b", "c", "d", "e"):
            r = http.post("/api/admin/token", json={"username": name, "password": "x"},
                          headers={"x-forwarded-for": "192.0.2.7"})  # fmt: skip
            assert r.status_code == 401
        assert _sign_in(http, "ed", **{"x-forwarded-for": "192.0.2.7"}).status_code == 429
        assert _sign_in(http, "ed", **{"x-forwarded-for": "192.0.2.8"}).status_code == 200
        clock.advance(60)
        assert _sign_in(http, "ed", **{"x-forwarded-for": "192.0.2.7"}).status_code == 200


def _audit(http: httpx.Client, token: str, study: str) -> list[dict]:
    r = http.get(f"/api/admin/studies/{study}/audit", headers=_bearer(token))
    assert r.status_code == 200, r.text
    return r.json()


def test_collaborators_and_the_audit_log_from_the_api_and_the_command_line(live, http):
    _accounts(live.db_url)
    root = _sign_in(http, "root").json()["token"]
    small = {"name": "small", "trials_per_setting": 1, "conditions": [{"name": "a"}], **OWN_CODES}
    assert http.post("/api/admin/studies", json=small, headers=_bearer(root)).status_code == 201
    # The admin who created it owns it; they make olive an owner too.
    owners = http.get("/api/admin/studies/small/collaborators", headers=_bearer(root)).json()
    assert owners == [{"username": "root", "role": "owner"}]
    http.put("/api/admin/studies/small/collaborators/olive", json={"role": "owner"},
             headers=_bearer(root))  # fmt: skip
    olive = _sign_in(http, "olive").json()["token"]
    r = http.put("/api/admin/studies/small/collaborators/ed", json={"role": "editor"},
                 headers=_bearer(olive))  # fmt: skip
    assert r.json() == {"username": "ed", "role": "editor"}
    bad = http.put("/api/admin/studies/small/collaborators/ed", json={"role": "boss"},
                   headers=_bearer(olive))  # fmt: skip
    assert bad.status_code == 422 and "role" in bad.json()["detail"]
    nobody = http.put("/api/admin/studies/small/collaborators/zed", json={"role": "viewer"},
                      headers=_bearer(olive))  # fmt: skip
    assert nobody.status_code == 404 and "no experimenter named 'zed'" in nobody.json()["detail"]
    ed = _sign_in(http, "ed").json()["token"]
    # A new study is a draft: the editor opens it, then pauses it.
    http.post("/api/admin/studies/small/state", json={"state": "open"}, headers=_bearer(ed))
    http.post("/api/admin/studies/small/state", json={"state": "paused"}, headers=_bearer(ed))
    config = {**small, "trials_per_setting": 2}
    assert http.put("/api/admin/studies/small", json=config, headers=_bearer(ed)).status_code == 200
    # The command line: make vi a viewer, take ed's role, and it is audited as the CLI.
    cli = [sys.executable, "-m", "server.cli", "study", "collaborators", "small",
           "--db", live.db_url]  # fmt: skip
    out = subprocess.run([*cli, "--add", "vi=viewer"], capture_output=True, text=True, check=True)
    assert {"username": "vi", "role": "viewer"} in json.loads(out.stdout)
    out = subprocess.run([*cli, "--remove", "ed"], capture_output=True, text=True, check=True)
    assert "ed" not in [c["username"] for c in json.loads(out.stdout)]
    assert http.get("/api/admin/studies/small", headers=_bearer(ed)).status_code == 403
    # Removing the last owner is refused; with two, one may go.
    http.delete("/api/admin/studies/small/collaborators/root", headers=_bearer(olive))
    last = http.delete("/api/admin/studies/small/collaborators/olive", headers=_bearer(olive))
    assert last.status_code == 409 and "only owner" in last.json()["detail"]

    entries = _audit(http, olive, "small")[::-1]  # oldest first
    cli_user = entries[7]["actor"]
    assert cli_user.startswith("cli:")
    assert [(e["actor"], e["action"], e["data"].get("username")) for e in entries] == [
        ("root", "study-created", None),
        ("root", "collaborator-set", "root"),
        ("root", "collaborator-set", "olive"),
        ("olive", "collaborator-set", "ed"),
        ("ed", "state", None),
        ("ed", "state", None),
        ("ed", "config-updated", None),
        (cli_user, "collaborator-set", "vi"),
        (cli_user, "collaborator-removed", "ed"),
        ("olive", "collaborator-removed", "root"),
    ]
    assert entries[4]["data"] == {"before": "draft", "after": "open"}
    assert entries[5]["data"] == {"before": "open", "after": "paused"}
    assert entries[3]["data"] == {"username": "ed", "role": "editor", "before": None}
    # Only owners read it.
    vi = _sign_in(http, "vi").json()["token"]
    assert http.get("/api/admin/studies/small/audit", headers=_bearer(vi)).status_code == 403


@pytest.mark.parametrize("admin", [False, True])
def test_accounts_are_created_by_admins_only(live, http, admin):
    _accounts(live.db_url)
    token = _sign_in(http, "root" if admin else "olive").json()["token"]
    body = {"username": "newbie", "password": "long enough pass", "admin": False}
    r = http.post("/api/admin/accounts", json=body, headers=_bearer(token))
    assert r.status_code == (201 if admin else 403)
    if admin:
        assert _sign_in(http, "newbie").status_code == 401  # its password is not ours
        short = http.post("/api/admin/accounts", json={"username": "x", "password": "short"},
                          headers=_bearer(token))  # fmt: skip
        assert short.status_code == 422 and "password" in short.json()["detail"]


def test_the_command_line_creates_an_admin_and_a_study_with_its_owner(tmp_path):
    db = f"sqlite:///{tmp_path / 'cli.db'}"
    config = tmp_path / "study.json"
    config.write_text(json.dumps({"name": "lab", "trials_per_setting": 1}))

    def cli(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "server.cli", *args, "--db", db],
                              input=stdin, capture_output=True, text=True)  # fmt: skip

    made = cli("admin", "create", "--username", "pi", "--admin", "--password-stdin",
               stdin="a long enough password\n")  # fmt: skip
    assert made.returncode == 0 and "admin 'pi' created" in made.stdout
    cli("admin", "create", "--username", "ra", "--password-stdin", stdin="another long one\n")
    assert cli("study", "create", "--config", str(config), "--owner", "ra").returncode == 0
    listed = json.loads(cli("study", "collaborators", "lab").stdout)
    assert listed == [{"username": "ra", "role": "owner"}]
    bad = cli("study", "collaborators", "lab", "--add", "ra=boss")
    assert bad.returncode == 2 and "role must be one of" in bad.stderr
    log = json.loads(cli("study", "audit", "lab").stdout)
    assert [e["action"] for e in log] == ["collaborator-set", "study-created"]
    assert all(e["actor"].startswith("cli:") for e in log)
