"""The one settings object: what `influence serve --help` lists and where values come from."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest
from pydantic import ValidationError

from server.settings import Settings, add_arguments, from_arguments


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(argv)


def test_serve_help_lists_every_setting_with_its_variable_and_default():
    out = subprocess.run(
        [sys.executable, "-m", "server.cli", "serve", "--help"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    flat = " ".join(out.split())
    for name in Settings.model_fields:
        assert "--" + name.replace("_", "-") in out
        assert "$INFLUENCE_" + name.upper() in flat
    assert "default 12.0" in flat  # the token lifetime


def test_options_beat_the_environment_which_beats_the_env_file(tmp_path, monkeypatch):
    env_file = tmp_path / "influence.env"
    env_file.write_text(
        "INFLUENCE_TOKEN_HOURS=2\nINFLUENCE_PORT=9001\n"
        "INFLUENCE_ALLOWED_ORIGINS=https://a.example.org, https://b.example.org\n"
    )
    monkeypatch.setenv("INFLUENCE_PORT", "9002")
    settings = from_arguments(_parse("--env-file", str(env_file), "--db", "sqlite:///x.db"))
    assert settings.token_hours == 2.0 and settings.port == 9002
    assert settings.db == "sqlite:///x.db"
    assert settings.allowed_origins == ["https://a.example.org", "https://b.example.org"]
    assert from_arguments(_parse("--env-file", str(env_file), "--port", "9003")).port == 9003
    # What a worker process reads back from the parent's environment is the same.
    for key, value in settings.environment().items():
        monkeypatch.setenv(key, value)
    assert Settings() == settings


def test_a_bad_setting_is_refused_with_its_name():
    with pytest.raises(ValidationError, match="allowed_origins"):
        Settings(allowed_origins=["lab.example.org"])
    bad = subprocess.run(
        [sys.executable, "-m", "server.cli", "serve", "--token-hours", "0"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert bad.returncode == 2 and "error: token_hours:" in bad.stderr


def test_allowed_origins_may_call_the_api_from_a_browser_and_others_may_not(tmp_path):
    import httpx

    from tests.conftest import LiveServer

    db = f"sqlite:///{tmp_path / 'cors.db'}"
    settings = Settings(db=db, allowed_origins=["https://lab.example.org"])
    with LiveServer(db, settings=settings) as live, httpx.Client(base_url=live.url) as http:

        def preflight(origin: str) -> httpx.Response:
            return http.options("/api/admin/studies", headers={
                "origin": origin, "access-control-request-method": "GET",
                "access-control-request-headers": "authorization"})  # fmt: skip

        ok = preflight("https://lab.example.org")
        assert ok.status_code == 200
        assert ok.headers["access-control-allow-origin"] == "https://lab.example.org"
        assert "access-control-allow-origin" not in preflight("https://evil.example").headers
    # Without the setting no origin but the server's own is allowed.
    with LiveServer(db) as live, httpx.Client(base_url=live.url) as http:
        asks = {"origin": "https://lab.example.org", "access-control-request-method": "GET"}
        r = http.options("/api/admin/studies", headers=asks)
        assert "access-control-allow-origin" not in r.headers
