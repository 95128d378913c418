"""Accounts over real HTTP and the command line, on both databases: changing one's own
password, an admin's reset that forces a change at the next sign-in, disabling an account
(its tokens stop at once) and enabling it, the length cap, and the audit log of each."""

from __future__ import annotations

import json
import subprocess
import sys
from datetime import UTC, datetime, timedelta

import httpx
import pytest

from server.store.auth import (
    MAX_PASSWORD,
    Limit,
    Unauthorized,
    create_experimenter,
    sign_in,
)
from server.store.db import make_engine, migrate, session_factory, transaction
from server.store.errors import Invalid

PASSWORD = "correct horse battery"
NEW = "a brand new passphrase"


def _accounts(db_url: str, **people: bool) -> None:
    engine = make_engine(db_url)
    with transaction(session_factory(engine)) as s:
        for name, admin in people.items():
            create_experimenter(s, name, PASSWORD, admin=admin)
    engine.dispose()


def _token(http: httpx.Client, name: str, password: str = PASSWORD) -> httpx.Response:
    return http.post("/api/admin/token", json={"username": name, "password": password})


def _as(token: str) -> dict[str, str]:
    return {"authorization": f"Bearer {token}"}


def _change(http: httpx.Client, token: str, current: str, new: str) -> httpx.Response:
    body = {"current_password": current, "new_password": new}
    return http.post("/api/admin/password", json=body, headers=_as(token))


def _log(http: httpx.Client, admin: str) -> list[dict]:
    """The accounts' audit log, oldest first."""
    r = http.get("/api/admin/audit", headers=_as(admin))
    assert r.status_code == 200, r.text
    return r.json()[::-1]


def test_a_password_change_needs_the_current_password_and_the_old_one_stops_working(live, http):
    _accounts(live.db_url, root=True, olive=False)
    here, there = _token(http, "olive").json()["token"], _token(http, "olive").json()["token"]
    wrong = _change(http, here, "not my password", NEW)
    assert wrong.status_code == 403 and "current password is not right" in wrong.json()["detail"]
    same = _change(http, here, PASSWORD, PASSWORD)
    assert same.status_code == 422 and "not the current one" in same.json()["detail"]
    short = _change(http, here, PASSWORD, "short")
    assert short.status_code == 422 and "new_password" in short.json()["detail"]
    assert _token(http, "olive", NEW).status_code == 401  # nothing changed so far
    done = _change(http, here, PASSWORD, NEW)
    assert done.status_code == 200 and done.json() == {"changed": True, "other_tokens_revoked": 1}
    # This session goes on; every other one signs in again, with the new password only.
    assert http.get("/api/admin/me", headers=_as(here)).status_code == 200
    assert http.get("/api/admin/me", headers=_as(there)).status_code == 401
    assert _token(http, "olive").status_code == 401
    assert _token(http, "olive", NEW).status_code == 200
    root = _token(http, "root").json()["token"]
    changes = [e for e in _log(http, root) if e["action"] == "password-changed"]
    assert [(e["actor"], e["data"]) for e in changes] == [
        ("olive", {"username": "olive", "after_reset": False, "tokens_revoked": 1})
    ]


def test_wrong_current_passwords_count_toward_the_sign_in_limit(live, http):
    _accounts(live.db_url, olive=False)
    token = _token(http, "olive").json()["token"]
    for _ in range(5):  # a stolen token guessing the password: five tries, then wait
        assert _change(http, token, "a guess", NEW).status_code == 403
    limited = _change(http, token, PASSWORD, NEW)
    assert limited.status_code == 429 and limited.json()["detail"].startswith("too many")
    assert _token(http, "olive").status_code == 429  # the account's limit: sign-in too


def test_an_admin_reset_forces_a_password_change_at_the_next_sign_in(live, http):
    _accounts(live.db_url, root=True, olive=False)
    root, before = _token(http, "root").json()["token"], _token(http, "olive").json()["token"]
    assert (
        http.post("/api/admin/accounts/olive/reset", json={}, headers=_as(root)).status_code == 422
    )
    r = http.post("/api/admin/accounts/olive/reset", json={"confirm": True}, headers=_as(root))
    assert r.status_code == 200 and r.json()["must_change_password"] is True
    temporary = r.json()["temporary_password"]
    assert len(temporary) >= 16
    # Her sessions end at once, and her old password is gone.
    assert http.get("/api/admin/me", headers=_as(before)).status_code == 401
    assert _token(http, "olive").status_code == 401
    signed = _token(http, "olive", temporary)
    assert signed.status_code == 200 and signed.json()["must_change_password"] is True
    token = signed.json()["token"]
    # Until she has chosen her own, the account can do nothing but change it.
    for method, path in (("GET", "/api/admin/studies"), ("GET", "/api/admin/options"),
                         ("GET", "/api/admin/studies/demo")):  # fmt: skip
        refused = http.request(method, path, headers=_as(token))
        assert refused.status_code == 403, path
        assert refused.json()["reason"] == "password-change-required"
        assert "choose a new one" in refused.json()["detail"]
    me = http.get("/api/admin/me", headers=_as(token)).json()
    assert me == {"username": "olive", "admin": False, "must_change_password": True}
    assert _change(http, token, temporary, NEW).status_code == 200
    assert http.get("/api/admin/studies", headers=_as(token)).status_code == 200
    assert http.get("/api/admin/me", headers=_as(token)).json()["must_change_password"] is False
    assert _token(http, "olive", temporary).status_code == 401
    assert _token(http, "olive", NEW).json()["must_change_password"] is False
    # An admin changes their own password instead of resetting it.
    own = http.post("/api/admin/accounts/root/reset", json={"confirm": True}, headers=_as(root))
    assert own.status_code == 409 and "change your own password" in own.json()["detail"]
    nobody = http.post("/api/admin/accounts/zed/reset", json={"confirm": True}, headers=_as(root))
    assert nobody.status_code == 404
    log = _log(http, root)
    assert [(e["actor"], e["action"], e["data"]) for e in log if e["actor"] != "system"] == [
        ("root", "password-reset", {"username": "olive", "tokens_revoked": 1}),
        ("olive", "password-changed",
         {"username": "olive", "after_reset": True, "tokens_revoked": 0}),
    ]  # fmt: skip
    assert temporary not in json.dumps(log)


def test_disabling_an_account_revokes_its_tokens_at_once_and_blocks_sign_in(live, http):
    _accounts(live.db_url, root=True, olive=False)
    root, token = _token(http, "root").json()["token"], _token(http, "olive").json()["token"]
    assert http.get("/api/admin/studies", headers=_as(token)).status_code == 200
    off = http.put("/api/admin/accounts/olive/disabled", json={"disabled": True}, headers=_as(root))
    assert off.status_code == 200 and off.json()["disabled"] is True
    r = http.get("/api/admin/studies", headers=_as(token))
    assert r.status_code == 401 and "disabled" in r.json()["detail"]
    assert http.post("/api/admin/sign-out", headers=_as(token)).status_code == 401
    refused = _token(http, "olive")
    assert refused.status_code == 401 and "disabled" in refused.json()["detail"]
    # Only whoever knows the password learns it is disabled.
    assert _token(http, "olive", "a wrong one").json() == {"detail": "wrong username or password"}
    listed = {a["username"]: a for a in http.get("/api/admin/accounts", headers=_as(root)).json()}
    assert listed["olive"]["disabled"] is True and listed["root"]["disabled"] is False
    # Disabling again changes (and records) nothing; no one disables themselves.
    again = http.put("/api/admin/accounts/olive/disabled", json={"disabled": True},
                     headers=_as(root))  # fmt: skip
    assert again.status_code == 200
    own = http.put("/api/admin/accounts/root/disabled", json={"disabled": True}, headers=_as(root))
    assert own.status_code == 409 and "your own account" in own.json()["detail"]
    on = http.put("/api/admin/accounts/olive/disabled", json={"disabled": False}, headers=_as(root))
    assert on.status_code == 200 and on.json()["disabled"] is False
    assert http.get("/api/admin/me", headers=_as(token)).status_code == 401  # stays revoked
    fresh = _token(http, "olive")
    assert fresh.status_code == 200
    assert http.get("/api/admin/me", headers=_as(fresh.json()["token"])).status_code == 200
    log = [(e["actor"], e["action"], e["data"]) for e in _log(http, root)]
    assert log == [
        ("system", "account-created", {"username": "root", "admin": True}),
        ("system", "account-created", {"username": "olive", "admin": False}),
        ("root", "account-disabled", {"username": "olive", "tokens_revoked": 1}),
        ("root", "account-enabled", {"username": "olive"}),
    ]


def test_a_password_longer_than_the_cap_is_refused_by_the_api_and_the_store(live, http):
    _accounts(live.db_url, root=True)
    root = _token(http, "root").json()["token"]
    long = "x" * (MAX_PASSWORD + 1)
    made = http.post("/api/admin/accounts", json={"username": "lo", "password": long},
                     headers=_as(root))  # fmt: skip
    assert made.status_code == 422 and "password" in made.json()["detail"]
    assert _change(http, root, PASSWORD, long).status_code == 422
    engine = make_engine(live.db_url)
    with pytest.raises(Invalid, match=f"at most {MAX_PASSWORD} characters"):
        with transaction(session_factory(engine)) as s:
            create_experimenter(s, "lo", long)
    engine.dispose()
    ok = http.post("/api/admin/accounts", json={"username": "lo", "password": "y" * MAX_PASSWORD},
                   headers=_as(root))  # fmt: skip
    assert ok.status_code == 201
    assert _token(http, "lo", "y" * MAX_PASSWORD).status_code == 200


def test_the_command_line_changes_resets_disables_and_enables_accounts(db_url):
    def cli(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "server.cli", "admin", *args, "--db", db_url],
                              input=stdin, capture_output=True, text=True)  # fmt: skip

    def signs_in(password: str) -> bool:
        engine = make_engine(db_url)
        try:
            sign_in(session_factory(engine), "ra", password, "test", now=datetime.now(UTC),
                    lifetime=timedelta(hours=1), limit=Limit(failures=100))  # fmt: skip
            return True
        except Unauthorized:
            return False
        finally:
            engine.dispose()

    migrate(db_url)
    assert (
        cli("create", "--username", "ra", "--password-stdin", stdin=f"{PASSWORD}\n").returncode == 0
    )
    wrong = cli("password", "--username", "ra", "--password-stdin", stdin=f"guess\n{NEW}\n")
    assert wrong.returncode == 2 and "current password is not right" in wrong.stderr
    long = cli("create", "--username", "lo", "--password-stdin", stdin="z" * 300 + "\n")
    assert long.returncode == 2 and f"at most {MAX_PASSWORD}" in long.stderr
    changed = cli("password", "--username", "ra", "--password-stdin", stdin=f"{PASSWORD}\n{NEW}\n")
    assert changed.returncode == 0 and "password of 'ra' changed" in changed.stdout
    assert signs_in(NEW) and not signs_in(PASSWORD)
    reset = cli("reset", "--username", "ra")
    assert reset.returncode == 0
    temporary = reset.stdout.strip().splitlines()[-1]
    assert "must-change-password" in cli("list").stdout
    assert signs_in(temporary) and not signs_in(NEW)
    assert cli("disable", "--username", "ra").returncode == 0
    assert "disabled" in cli("list").stdout.split("ra", 1)[1]
    assert not signs_in(temporary)
    assert cli("enable", "--username", "ra").returncode == 0
    assert signs_in(temporary)
    # The only enabled admin cannot be disabled: someone must be able to sign in and enable.
    cli("create", "--username", "pi", "--admin", "--password-stdin", stdin=f"{PASSWORD}\n")
    last = cli("disable", "--username", "pi")
    assert last.returncode == 2 and "only enabled admin" in last.stderr
    log = json.loads(cli("audit").stdout)[::-1]
    assert [e["action"] for e in log] == [
        "account-created", "password-changed", "password-reset", "account-disabled",
        "account-enabled", "account-created",
    ]  # fmt: skip
    assert all(e["actor"].startswith("cli:") for e in log)
    assert temporary not in json.dumps(log)
