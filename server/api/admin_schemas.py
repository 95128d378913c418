"""What the experimenter routes answer: one model per answer, so the OpenAPI description
says exactly what each route returns (and ``StudyConfig`` what a study may be)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict

from server.study.config import StudyConfig


class Out(BaseModel):
    # Answers are built from the store's rows; nothing unexpected may leave unseen.
    model_config = ConfigDict(extra="forbid")


class TokenOut(Out):
    token: str
    token_type: str
    expires_at: str


class Revoked(Out):
    revoked: bool


class Account(Out):
    username: str
    admin: bool


class SettingOption(Out):
    name: str
    title: str


class Options(Out):
    planners: list[str]
    settings: list[SettingOption]
    exports: list[str]
    defaults: StudyConfig


class ConditionOut(Out):
    name: str
    planner: str
    params: dict[str, Any]


class StudySummary(Out):
    name: str
    role: str
    version: int
    state: str
    placeholder_exits: list[str]  # exits still on a new study's codes: Prolific won't know them
    conditions: list[ConditionOut]
    config: StudyConfig
    created_at: str


class Collaborator(Out):
    username: str
    role: str


class Removed(Out):
    removed: str


class AuditEntry(Out):
    id: int
    at: str
    actor: str
    action: str
    data: dict[str, Any]


class Deleted(Out):
    participant: int
    trials: int
    responses: int
    events: int
    slot_freed: bool


class Links(Out):
    participant: str
    prolific: str
    preview: str


class Page(Out):
    offset: int
    limit: int
    total: int


class Monitor(Out):
    """Counts over every participant and one page of them (``people``); ``curves``: the
    pass % by interaction number per setting and condition."""

    study: str
    state: str
    version: int
    participants: int
    by_status: dict[str, int]
    by_condition: dict[str, dict[str, int]]
    screened_out: int
    timed_out: int
    excluded: int
    people: list[dict[str, Any]]
    page: Page
    curves: list[dict[str, Any]]


class Exclusion(Out):
    participant: int
    excluded: bool


class Tracker(Out):
    participant: int
    drive: int
    practice: bool
    secret: str
    path: str
