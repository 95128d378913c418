"""Experimenter routes: sign in and out, accounts (passwords, resets, disabling), studies,
collaborators, monitoring, exclusions, deletion on request, exports, links, the audit log.

Every route but sign-in needs an experimenter's bearer token, and each one
that names a study the caller's role in it (``server.store.roles``). A token
whose account an admin reset may only change the password, sign out and ask
who it is (``SignedInDep``); every other route answers it 403 until then.
"""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated, Any, Literal
from urllib.parse import urlencode

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import StreamingResponse
from pydantic import BaseModel, ConfigDict, Field

from analysis.curves import pass_by_interaction, records
from analysis.paper import sample
from server import planners
from server.api.admin_schemas import (
    Account,
    AccountRow,
    AuditEntry,
    Collaborator,
    Deleted,
    Exclusion,
    Links,
    Monitor,
    Options,
    PasswordChanged,
    PasswordReset,
    Removed,
    Revoked,
    StudySummary,
    TokenOut,
    Tracker,
)
from server.api.deps import (
    AdminDep,
    EditorDep,
    ExperimenterDep,
    OwnerDep,
    ReaderDep,
    SignedInDep,
    ViewerDep,
    writing,
)
from server.api.services import ServicesDep, services_of
from server.sim import scenarios
from server.store import audit, auth, deletion, exports, inperson, monitoring, roles, studies
from server.store.audit import Actor
from server.store.auth import (
    MAX_PASSWORD,
    MIN_PASSWORD,
    SIGN_IN_MAX,
    Limit,
    create_experimenter,
    revoke_token,
    sign_in,
)
from server.store.errors import Conflict
from server.store.models import PARTICIPANT_STATUSES, ROLES, Study
from server.study.config import StudyConfig

router = APIRouter(prefix="/api/admin")
# Ids and offsets the databases cannot hold are no participant's, refused as invalid:
# else the driver fails to bind them (a 500). The tables' keys are INTEGER (32 bits on
# PostgreSQL); an offset is a 64-bit integer on both databases.
RowId = Annotated[int, Path(ge=1, le=2**31 - 1)]
MAX_OFFSET = 2**63 - 1


class SignIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: str = Field(max_length=100)
    password: str = Field(max_length=SIGN_IN_MAX)


class NewAccount(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: str = Field(min_length=1, max_length=100, pattern=r"^\S(.*\S)?$")
    password: str = Field(min_length=MIN_PASSWORD, max_length=MAX_PASSWORD)
    admin: bool = False


class PasswordChange(BaseModel):
    model_config = ConfigDict(extra="forbid")
    current_password: str = Field(max_length=SIGN_IN_MAX)
    new_password: str = Field(min_length=MIN_PASSWORD, max_length=MAX_PASSWORD)


class ResetBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    confirm: Literal[True] = Field(
        description="must be true: the account's password is replaced and its tokens revoked"
    )


class DisabledBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    disabled: bool = Field(description="true: no sign-in and every token revoked; false: enabled")


class RoleBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    role: Literal["owner", "editor", "viewer"]


class DeleteBody(BaseModel):
    """Whom to delete: their recruitment id or their participant token, and a confirmation."""

    model_config = ConfigDict(extra="forbid")
    external_id: str | None = Field(None, min_length=1, max_length=200)
    token: str | None = Field(None, min_length=1, max_length=64)
    confirm: Literal[True] = Field(
        description="must be true: the participant's data is gone for good"
    )


class StateBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    state: Literal["open", "paused", "closed"]


class ReasonBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    reason: str = Field(min_length=1, max_length=2000)


def _summary(study: Study, role: str) -> dict[str, Any]:
    config = studies.study_config(study)
    return {
        "name": study.name,
        "role": role,
        "version": study.version,
        "state": study.state,
        # Exits still on the codes a new study starts with: Prolific would not know them.
        "placeholder_exits": config.placeholder_exits(),
        "conditions": [
            {"name": c.name, "planner": c.planner, "params": c.params} for c in config.conditions
        ],
        "config": config.model_dump(mode="json"),
        "created_at": study.created_at.isoformat(),
    }


@router.post("/token", response_model=TokenOut)
def token(body: SignIn, request: Request, services: ServicesDep) -> dict[str, Any]:
    """Sign in: a bearer token that ends after the configured lifetime (429 past the limit)."""
    settings = services.settings
    address = request.client.host if request.client else "unknown"
    token, expires, must_change = sign_in(
        services.sessions, body.username, body.password, address,
        now=services.clock.now(), lifetime=timedelta(hours=settings.token_hours),
        limit=_limit(request),
    )  # fmt: skip
    return {"token": token, "token_type": "bearer", "expires_at": expires.isoformat(),
            "must_change_password": must_change}  # fmt: skip


def _limit(request: Request) -> Limit:
    settings = services_of(request.app).settings
    return Limit(settings.sign_in_failures, settings.sign_in_window_s)


@router.post("/sign-out", response_model=Revoked)
def sign_out(caller: SignedInDep, request: Request, services: ServicesDep) -> dict[str, bool]:
    """Revoke the token this request came with."""
    with writing(request) as session:
        revoke_token(session, caller.token_id, services.clock.now())
    return {"revoked": True}


@router.get("/me", response_model=Account)
def me(caller: SignedInDep) -> dict[str, Any]:
    return {"username": caller.username, "admin": caller.is_admin,
            "must_change_password": caller.must_change_password}  # fmt: skip


@router.post("/password", response_model=PasswordChanged)
def change_password(
    body: PasswordChange, request: Request, services: ServicesDep, caller: SignedInDep
) -> dict[str, Any]:
    """Change one's own password, giving the current one (403 if it is wrong; wrong ones
    count toward the sign-in limit). Every other token of the account is revoked; this
    one keeps working, and after an admin's reset it may do everything again."""
    address = request.client.host if request.client else "unknown"
    n = auth.change_password(
        services.sessions, caller.username, body.current_password, body.new_password,
        address, now=services.clock.now(), limit=_limit(request),
        actor=Actor(caller.id, caller.username), keep_token=caller.token_id,
    )  # fmt: skip
    return {"changed": True, "other_tokens_revoked": n}


@router.get("/accounts", response_model=list[AccountRow])
def list_accounts(_: AdminDep, session: ReaderDep) -> list[dict[str, Any]]:
    return auth.accounts(session)


@router.post("/accounts", status_code=201, response_model=Account)
def create_account(body: NewAccount, request: Request, caller: AdminDep) -> dict[str, Any]:
    actor = Actor(caller.id, caller.username)
    with writing(request) as session:
        person = create_experimenter(session, body.username, body.password, body.admin, actor)
        return {"username": person.username, "admin": person.is_admin}


@router.post("/accounts/{username}/reset", response_model=PasswordReset)
def reset_password(
    username: str, body: ResetBody, request: Request, services: ServicesDep, caller: AdminDep
) -> dict[str, Any]:
    """Give the account a temporary password, shown once in the answer: its tokens are
    revoked, and after signing in with it the account can only choose a new one."""
    actor = Actor(caller.id, caller.username)
    with writing(request) as session:
        temporary = auth.reset_password(session, username, actor, services.clock.now())
    return {"username": username, "temporary_password": temporary, "must_change_password": True}


@router.put("/accounts/{username}/disabled", response_model=AccountRow)
def set_disabled(
    username: str, body: DisabledBody, request: Request, services: ServicesDep, caller: AdminDep
) -> dict[str, Any]:
    """Disable an account (its tokens stop working at once; it cannot sign in) or enable it."""
    actor = Actor(caller.id, caller.username)
    with writing(request) as session:
        now = services.clock.now()
        return auth.account_row(auth.set_disabled(session, username, body.disabled, actor, now))


@router.get("/audit", response_model=list[AuditEntry])
def accounts_audit(_: AdminDep, session: ReaderDep) -> list[dict[str, Any]]:
    """Changes to accounts, newest first (the last 1000): created, passwords changed and
    reset, disabled and enabled, tokens revoked."""
    return audit.entries(session, None)


@router.get("/options", response_model=Options)
def options(_: ExperimenterDep) -> dict[str, Any]:
    """What a study configuration may name: planners and road settings."""
    return {
        "planners": planners.names(),
        "settings": [{"name": n, "title": scenarios.get(n).title} for n in scenarios.names()],
        "exports": exports.table_names(),
        "raw_id_exports": sorted(exports.RAW_ID_TABLES),  # an owner's only, and audited
        # The lists the page shows, from the one place each is defined.
        "statuses": list(PARTICIPANT_STATUSES),
        "roles": list(ROLES),
        "defaults": StudyConfig(name="new-study").model_dump(),
    }


@router.get("/studies", response_model=list[StudySummary])
def list_studies(caller: ExperimenterDep, session: ReaderDep) -> list[dict[str, Any]]:
    """The studies the caller has a role in (every study for an admin)."""
    return [_summary(s, role) for s, role in roles.visible_studies(session, caller)]


@router.post("/studies", status_code=201, response_model=StudySummary)
def create_study(config: StudyConfig, request: Request, caller: AdminDep) -> dict[str, Any]:
    actor = Actor(caller.id, caller.username)
    with writing(request) as session:
        study = studies.create_study(session, config, actor)
        roles.make_owner(session, study, actor)
        return _summary(study, "owner")


@router.get("/studies/{name}", response_model=StudySummary)
def show_study(name: str, access: ViewerDep, session: ReaderDep) -> dict[str, Any]:
    return _summary(studies.get_study(session, name), access.role)


@router.put("/studies/{name}", response_model=StudySummary)
def update_study(
    name: str, config: StudyConfig, request: Request, access: EditorDep
) -> dict[str, Any]:
    with writing(request) as session:
        return _summary(studies.update_study(session, name, config, access.actor), access.role)


@router.post("/studies/{name}/state", response_model=StudySummary)
def set_state(name: str, body: StateBody, request: Request, access: EditorDep) -> dict[str, Any]:
    with writing(request) as session:
        return _summary(studies.set_state(session, name, body.state, access.actor), access.role)


@router.get("/studies/{name}/collaborators", response_model=list[Collaborator])
def collaborators(name: str, _: OwnerDep, session: ReaderDep) -> list[dict[str, str]]:
    return roles.collaborators(session, studies.get_study(session, name))


@router.put("/studies/{name}/collaborators/{username}", response_model=Collaborator)
def set_collaborator(
    name: str, username: str, body: RoleBody, request: Request, access: OwnerDep
) -> dict[str, str]:
    """Add an account to the study with a role, or change its role."""
    with writing(request) as session:
        study = studies.get_study(session, name)
        return roles.set_role(session, study, username, body.role, access.actor)


@router.delete("/studies/{name}/collaborators/{username}", response_model=Removed)
def remove_collaborator(
    name: str, username: str, request: Request, access: OwnerDep
) -> dict[str, str]:
    with writing(request) as session:
        roles.remove(session, studies.get_study(session, name), username, access.actor)
    return {"removed": username}


@router.get("/studies/{name}/audit", response_model=list[AuditEntry])
def audit_log(name: str, access: OwnerDep, session: ReaderDep) -> list[dict[str, Any]]:
    """Who changed what, newest first (the last 1000 entries)."""
    return audit.entries(session, access.study_id)


@router.post("/studies/{name}/participants/delete", response_model=Deleted)
def delete_participant(
    name: str, body: DeleteBody, request: Request, access: OwnerDep
) -> dict[str, Any]:
    """Delete a participant's data on request: trials, trajectories, responses, events."""
    with writing(request) as session:
        return deletion.delete_participant(
            session, name, external_id=body.external_id, token=body.token, actor=access.actor
        )


@router.get("/studies/{name}/links", response_model=Links)
def links(name: str, request: Request, _: ViewerDep, session: ReaderDep) -> dict[str, str]:
    """Recruitment links; the platform captures the URL parameters they carry."""
    study = studies.get_study(session, name)
    base = str(request.base_url).rstrip("/") + f"/s/{study.name}"
    prolific = urlencode({"PROLIFIC_PID": "{{%PROLIFIC_PID%}}", "STUDY_ID": "{{%STUDY_ID%}}",
                          "SESSION_ID": "{{%SESSION_ID%}}"}, safe="{}%")  # fmt: skip
    # No MTurk link: its external question cannot work under this platform's security
    # policy (frame-ancestors 'none', form-action 'self'), so MTurk is not offered.
    return {
        "participant": base,
        "prolific": f"{base}?{prolific}",
        "preview": f"{base}?{urlencode({'preview': study.preview_key})}",
    }


@router.get("/studies/{name}/monitor", response_model=Monitor)
def monitor(
    name: str, access: ViewerDep, session: ReaderDep,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
    limit: Annotated[int, Query(ge=1, le=monitoring.MAX_PAGE)] = monitoring.PAGE,
    include_incomplete: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """Counts over every participant; ``people`` lists ``limit`` of them from ``offset``
    (recruitment ids raw for editors and owners, pseudonyms for viewers: ``ids`` says
    which), each with a quality flag; ``curves`` the pass % by interaction number per
    setting and condition, of completers only unless ``include_incomplete`` (as
    ``influence analyze``); ``curves_sample`` says who the curves left out and why."""
    watched = monitoring.monitor(session, name, offset, limit, role=access.role)
    trials = monitoring.choices(session, name).assign(excluded=0)  # excluded: already out
    kept, who = sample(trials, include_incomplete)
    return {**watched, "curves": records(pass_by_interaction(kept)), "curves_sample": who}


@router.post("/studies/{name}/participants/{pid}/{action}", response_model=Exclusion)
def exclude_or_include(
    name: str, pid: RowId, action: Literal["exclude", "include"], body: ReasonBody,
    request: Request, access: EditorDep,
) -> dict[str, Any]:  # fmt: skip
    """Exclude a participant from the analysis, or include them again; the reason is logged."""
    with writing(request) as session:
        p = monitoring.set_excluded(
            session, name, pid, action == "exclude", body.reason, access.actor
        )
        return {"participant": p.id, "excluded": p.excluded}


@router.get("/studies/{name}/participants/{pid}/tracker", response_model=Tracker)
def tracker(
    name: str, pid: RowId, request: Request, services: ServicesDep, _: EditorDep, session: ReaderDep
) -> dict[str, Any]:
    """The secret the lab's motion tracker presents to feed this participant's running drive.

    A new one for every drive; it is never shown on the participant's page.
    """
    p = monitoring.participant_in(session, name, pid)
    if not studies.version_config(session, p.study_id, p.study_version).in_person.tracker:
        raise Conflict(f"study {name!r} does not use a motion tracker (in_person.tracker)")
    # From the participant's row: any worker answers, whichever one runs the drive.
    feed = inperson.feed(session, p.token, services.clock.now())
    if feed is None:
        raise Conflict(f"no drive is running for participant {pid}")
    return {
        "participant": p.id,
        "drive": feed.index,
        "practice": feed.practice,
        "secret": feed.secret,
        "path": f"/ws/p/{p.token}/input?{urlencode({'secret': feed.secret})}",
    }


@router.get("/studies/{name}/export/{table}")
def export(
    name: str,
    table: str,
    request: Request,
    services: ServicesDep,
    access: ViewerDep,
    session: ReaderDep,
    format: Literal["csv", "json"] = "csv",
    ids: Literal["pseudonyms", "raw"] = "pseudonyms",
) -> StreamingResponse:
    """A table of the study's data; recruitment ids as pseudonyms unless an owner asks for
    ``ids=raw``, or for the bonus table (Prolific's own ids), which the audit log records
    (``exports.authorize``, the rule the command line follows too)."""
    study = studies.get_study(session, name)  # 404 before the stream starts
    grant = exports.authorize(study, table, access.role, raw_ids=ids == "raw")
    if grant.raw_ids:
        with writing(request) as s:
            grant.record(s, access.actor)

    def chunks():  # a session of its own: the request's closes when the route returns
        with services.readers() as s:
            yield from exports.stream(s, name, table, format, raw_ids=grant.raw_ids)

    media = "text/csv" if format == "csv" else "application/json"
    filename = f"{name}-{table}.{format}"
    return StreamingResponse(
        chunks(),
        media_type=media,
        headers={"content-disposition": f'attachment; filename="{filename}"'},
    )
