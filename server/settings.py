"""The server's settings: one object, read from an optional env file, the environment
(``INFLUENCE_*``) and ``influence serve``'s options, in rising order of precedence.

Secrets such as the database password belong in the environment or the service
manager's credentials (an env file readable only by the service), never in a
study's configuration.
"""

from __future__ import annotations

import argparse
import json
from typing import Annotated, Any

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

ENV_PREFIX = "INFLUENCE_"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="forbid")

    db: str = Field("sqlite:///influence.db", description="database URL")
    host: str = Field("127.0.0.1", description="address to listen on")
    port: int = Field(8000, ge=1, le=65535, description="port")
    workers: int = Field(1, ge=1, description="worker processes (PostgreSQL for more than 1)")
    log_level: str = Field("info", description="uvicorn log level")
    max_live_drives: int = Field(
        10, ge=1, description="live (in-person) drives each worker runs at once"
    )
    token_hours: float = Field(
        12.0, gt=0, le=24 * 90, description="hours an experimenter's sign-in token lasts"
    )
    sign_in_failures: int = Field(
        5, ge=1, description="failed sign-ins per account, and per address, within the window"
    )
    sign_in_window_s: int = Field(
        60, ge=1, description="seconds of the sign-in limit's window (then 429, Retry-After)"
    )
    # Comma-separated in the environment and on the command line.
    allowed_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="other origins whose pages may call the API (CORS), comma-separated",
    )
    trial_dir: str = Field(
        "",
        description="directory the worker processes share simulated trials in (with "
        "--workers > 1; default: a private temporary one per server)",
    )
    scheduler: str = Field(
        "",
        description="a Dask scheduler (tcp://HOST:PORT) the trial simulations run on "
        "(default: processes of this server, one per core)",
    )
    trial_store: str = Field(
        "",
        description="a Redis URL (redis://HOST:6379/0) the servers of every host share "
        "simulated trials in (default: none; each host simulates what it serves)",
    )
    trial_batch: int = Field(
        64,
        ge=0,
        le=256,
        description="most trials one simulation plans in lockstep (0: one trial at a time, "
        "each outcome planned alone, the path before batches)",
    )
    beat_s: float = Field(
        5.0, gt=0, le=3600, description="seconds between a server process's heartbeats"
    )
    dead_after_s: float = Field(
        30.0,
        gt=0,
        le=24 * 3600,
        description="seconds without a heartbeat after which a server process is dead and "
        "its live drives are stored as cut (several heartbeats: load delays one)",
    )
    forwarded_allow_ips: str = Field(
        "127.0.0.1",
        description="proxies trusted to tell the client's address (X-Forwarded-For)",
    )

    @field_validator("allowed_origins", mode="before")
    @classmethod
    def _origins(cls, value: Any) -> Any:
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                return json.loads(text)
            return [o.strip() for o in text.split(",") if o.strip()]
        return value

    @field_validator("allowed_origins")
    @classmethod
    def _http_origins(cls, value: list[str]) -> list[str]:
        for origin in value:
            if not origin.startswith(("http://", "https://")) or origin.count("/") != 2:
                raise ValueError(f"{origin!r} is not an origin such as https://lab.example.org")
        return value

    @model_validator(mode="after")
    def _beats_before_death(self) -> Settings:
        if self.dead_after_s < 2 * self.beat_s:
            raise ValueError(
                f"dead_after_s ({self.dead_after_s:g}) must be at least two heartbeats "
                f"(beat_s {self.beat_s:g}): one late beat must not make a live server dead"
            )
        return self

    def environment(self) -> dict[str, str]:
        """These settings as the environment variables that give them back (for workers)."""
        env = {}
        for name, value in self.model_dump().items():
            text = ",".join(value) if isinstance(value, list) else str(value)
            env[ENV_PREFIX + name.upper()] = text
        return env


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """One option per setting; ``--help`` names each one's variable and default."""
    parser.add_argument(
        "--env-file", help="read settings from this file too (lines NAME=value; INFLUENCE_...)"
    )
    for name, field in Settings.model_fields.items():
        default = field.get_default(call_default_factory=True)
        shown = ",".join(default) if isinstance(default, list) else default
        kind = field.annotation if field.annotation in (int, float) else str
        parser.add_argument(
            "--" + name.replace("_", "-"),
            dest=name,
            type=kind,
            default=None,
            help=f"{field.description} (${ENV_PREFIX}{name.upper()}; default {shown or 'none'})",
        )


def from_arguments(args: argparse.Namespace) -> Settings:
    """The settings: defaults < env file < environment < the options given."""
    given = {name: getattr(args, name) for name in Settings.model_fields}
    given = {k: v for k, v in given.items() if v is not None}
    return Settings(_env_file=getattr(args, "env_file", None), **given)  # type: ignore[call-arg]
