"""The HTTP edge is typed: every route says what it answers, and what a study may be."""

from __future__ import annotations

from server.api.app import create_app


def _spec(tmp_path) -> dict:  # type: ignore[no-untyped-def]
    return create_app(f"sqlite:///{tmp_path / 'o.db'}").openapi()


def test_every_json_route_describes_its_answer(tmp_path):
    untyped = []
    for path, methods in _spec(tmp_path)["paths"].items():
        if path.endswith("/export/{table}"):
            continue  # a file (CSV or JSON rows), streamed
        for method, op in methods.items():
            ok = next(code for code in op["responses"] if code.startswith("2"))
            schema = op["responses"][ok].get("content", {}).get("application/json", {})
            if schema.get("schema", {}) == {}:
                untyped.append(f"{method.upper()} {path}")
    assert untyped == []


def test_creating_and_updating_a_study_take_the_study_configuration(tmp_path):
    spec = _spec(tmp_path)
    config = spec["components"]["schemas"]["StudyConfig"]
    assert {"name", "settings", "conditions", "questions"} <= set(config["properties"])
    for method, path in (("post", "/api/admin/studies"), ("put", "/api/admin/studies/{name}")):
        body = spec["paths"][path][method]["requestBody"]["content"]["application/json"]
        assert body["schema"] == {"$ref": "#/components/schemas/StudyConfig"}, (method, path)
        answer = spec["paths"][path][method]["responses"]
        ok = next(code for code in answer if code.startswith("2"))
        assert answer[ok]["content"]["application/json"]["schema"] == {
            "$ref": "#/components/schemas/StudySummary"
        }
