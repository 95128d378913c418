"""Schemathesis fuzzes every route of the live server's OpenAPI description.

A real uvicorn server on a fresh SQLite file; its own ``/openapi.json`` is
the contract. Each operation gets a bounded number of generated requests
from a fixed seed, once anonymously and once with an experimenter's token,
and each request is sent twice: as generated, and with its path's names
swapped for ones that exist (the demo study, a started participant), so
the handlers behind the 404s are fuzzed too. No answer may be a 5xx, and
every documented answer must match its schema.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import hypothesis
import hypothesis.errors
import pytest
import schemathesis
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error, response_schema_conformance

from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from tests.conftest import LiveServer

SEED = 19
EXAMPLES = 8  # per operation, mode and kind of caller: the two runs take about a minute
PASSWORD = "correct horse battery"
CHECKS = [not_a_server_error, response_schema_conformance]

# One worker runs this module under pytest-xdist (`make test`, --dist loadgroup): its
# module-scoped server and schema are set up once, not once per worker.
pytestmark = pytest.mark.xdist_group("fuzz")


@pytest.fixture(scope="module")
def fuzzed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The server, an admin's token and a participant's, shared by both runs."""
    db = f"sqlite:///{tmp_path_factory.mktemp('fuzz') / 'fuzz.db'}"
    with LiveServer(db) as server:
        engine = make_engine(db)
        with transaction(session_factory(engine)) as s:
            create_experimenter(s, "ada", PASSWORD, admin=True)
        engine.dispose()
        with httpx.Client(base_url=server.url, timeout=60) as h:
            token = h.post("/api/admin/token", json={"username": "ada", "password": PASSWORD})
            started = h.post("/api/studies/demo/start", json={"params": {"PROLIFIC_PID": "fz"}})
        yield {
            "server": server,
            "admin": token.json()["token"],
            "known": {
                "study": "demo",
                "name": "demo",
                "token": started.json()["token"],
                "username": "ada",
                "pid": 1,
            },
        }


def _config() -> schemathesis.Config:
    return schemathesis.Config.from_dict({"seed": SEED})


@pytest.fixture(scope="module")
def api(fuzzed: dict[str, Any]) -> schemathesis.BaseSchema:
    server: LiveServer = fuzzed["server"]
    return schemathesis.openapi.from_url(f"{server.url}/openapi.json", config=_config())


def _send_both_ways(case: Any, fuzzed: dict[str, Any], headers: dict[str, str]) -> None:
    case.call_and_validate(headers=headers, checks=CHECKS)
    known = {k: v for k, v in fuzzed["known"].items() if k in (case.path_parameters or {})}
    if known:
        case.path_parameters = {**case.path_parameters, **known}
        case.call_and_validate(headers=headers, checks=CHECKS)


def _fuzz(api: schemathesis.BaseSchema, fuzzed: dict[str, Any], headers: dict[str, str]) -> None:
    """Every operation, valid and invalid inputs; the failures of all of them, reported at once."""
    failures = []
    for result in api.get_all_operations():
        operation = result.ok()
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            # The fixed seed and no example database: every run sends the same requests.
            @hypothesis.seed(SEED)
            @hypothesis.settings(
                max_examples=EXAMPLES,
                database=None,
                deadline=None,
                phases=[hypothesis.Phase.generate],
                suppress_health_check=list(hypothesis.HealthCheck),
            )
            @hypothesis.given(operation.as_strategy(generation_mode=mode))
            def run(case: Any) -> None:
                _send_both_ways(case, fuzzed, headers)

            try:
                run()
            except hypothesis.errors.Unsatisfiable:
                pass  # nothing in the operation can be invalid (no parameters, no body)
            except (Exception, BaseExceptionGroup) as exc:
                failures.append(f"{operation.label} ({mode.value}): {exc}")
    assert failures == [], "\n\n".join(failures)


def test_no_route_answers_an_anonymous_fuzzer_with_a_5xx_or_off_its_schema(api, fuzzed):
    _fuzz(api, fuzzed, {})


def test_no_route_answers_an_admin_fuzzer_with_a_5xx_or_off_its_schema(api, fuzzed):
    # Signing out would revoke the token the rest of the run uses (it is tested elsewhere).
    as_admin = api.exclude(path="/api/admin/sign-out")
    _fuzz(as_admin, fuzzed, {"authorization": f"Bearer {fuzzed['admin']}"})


def test_ids_and_offsets_past_the_databases_integers_are_refused_not_a_server_error(live, db_url):
    """What the fuzzer found: a huge participant id or page offset reached the database."""
    engine = make_engine(db_url)
    with transaction(session_factory(engine)) as s:
        create_experimenter(s, "ada", PASSWORD, admin=True)
    engine.dispose()
    with httpx.Client(base_url=live.url, timeout=60) as h:
        token = h.post("/api/admin/token", json={"username": "ada", "password": PASSWORD})
        h.headers["authorization"] = f"Bearer {token.json()['token']}"
        pid, offset = 2**31, 2**63  # one past a PostgreSQL INTEGER key, a 64-bit offset
        answers = [
            h.get("/api/admin/studies/demo/monitor", params={"offset": offset}),
            h.get(f"/api/admin/studies/demo/participants/{pid}/tracker"),
            h.post(f"/api/admin/studies/demo/participants/{pid}/exclude", json={"reason": "x"}),
        ]
        assert [r.status_code for r in answers] == [422, 422, 422]
        assert all(r.json()["errors"] for r in answers)
        # The largest id there can be is simply nobody's, the last offset an empty page.
        r = h.get(f"/api/admin/studies/demo/participants/{pid - 1}/tracker")
        assert r.status_code == 404
        last_page = h.get("/api/admin/studies/demo/monitor", params={"offset": offset - 1})
        assert last_page.status_code == 200 and last_page.json()["people"] == []
