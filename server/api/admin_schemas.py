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
    # An admin reset the password: this token may only change it (then it works as any).
    must_change_password: bool = False


class Revoked(Out):
    revoked: bool


class Account(Out):
    username: str
    admin: bool
    must_change_password: bool = False


class AccountRow(Account):
    disabled: bool
    created_at: str


class PasswordChanged(Out):
    changed: bool
    other_tokens_revoked: int  # every other session of the account signs in again


class PasswordReset(Out):
    username: str
    # Shown once, to pass on out of band; it must be changed at the next sign-in.
    temporary_password: str
    must_change_password: bool


class SettingOption(Out):
    name: str
    title: str


class Options(Out):
    planners: list[str]
    settings: list[SettingOption]
    exports: list[str]
    raw_id_exports: list[str]  # tables of raw recruitment ids by nature: owners only, audited
    defaults: StudyConfig
    statuses: list[str]  # every participant status, in the monitor's order
    roles: list[str]  # the roles in a study, each allowed what the ones before it are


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
    ids: str  # "raw" (editors and owners) or "pseudonyms" (viewers): how people's ids are shown
    people: list[dict[str, Any]]
    page: Page
    curves: list[dict[str, Any]]
    # Who the curves leave out and why (completers only unless include_incomplete).
    curves_sample: dict[str, Any]


class Exclusion(Out):
    participant: int
    excluded: bool


class Tracker(Out):
    participant: int
    drive: int
    practice: bool
    secret: str
    path: str
