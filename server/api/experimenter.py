"""Experimenter routes: sign in, studies, monitoring, exclusions, exports, links.

Every route but sign-in needs an experimenter's bearer token.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal
from urllib.parse import urlencode

from fastapi import APIRouter, Query, Request
from fastapi.responses import StreamingResponse
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from server import planners
from server.api.deps import ExperimenterDep, ReaderDep, writing
from server.sim import scenarios
from server.store import exports, monitoring, studies
from server.store.auth import issue_token
from server.store.db import transaction
from server.store.errors import Conflict, Invalid
from server.store.models import Study
from server.study.config import StudyConfig, validation_errors

router = APIRouter(prefix="/api/admin")


class SignIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: str = Field(max_length=100)
    password: str = Field(max_length=1000)


class StateBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    state: Literal["open", "paused", "closed"]


class ReasonBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    reason: str = Field(min_length=1, max_length=2000)


def _summary(study: Study) -> dict[str, Any]:
    return {
        "name": study.name,
        "version": study.version,
        "state": study.state,
        # Exits still on the codes a new study starts with: Prolific would not know them.
        "placeholder_exits": studies.study_config(study).placeholder_exits(),
        "conditions": [
            {"name": c.name, "planner": c.planner, "params": c.params}
            for c in study.conditions_of(study.version)
        ],
        "config": study.config,
        "created_at": study.created_at.isoformat(),
    }


def _parse_config(body: dict[str, Any]) -> StudyConfig:
    try:
        return StudyConfig.model_validate(body)
    except ValidationError as exc:
        errors = validation_errors(exc)
        raise ConfigErrors(errors) from None


class ConfigErrors(Invalid):
    def __init__(self, errors: list[dict[str, str]]) -> None:
        super().__init__("; ".join(f"{e['field'] or 'config'}: {e['message']}" for e in errors))
        self.errors = errors


@router.post("/token")
def sign_in(body: SignIn, request: Request) -> dict[str, str]:
    with transaction(request.app.state.sessions) as session:
        token = issue_token(session, body.username, body.password)
    return {"token": token, "token_type": "bearer"}


@router.get("/options")
def options(_: ExperimenterDep) -> dict[str, Any]:
    """What a study configuration may name: planners and road settings."""
    return {
        "planners": planners.names(),
        "settings": [{"name": n, "title": scenarios.get(n).title} for n in scenarios.names()],
        "exports": list(exports.ROWS),
        "defaults": StudyConfig(name="new-study").model_dump(),
    }


@router.get("/studies")
def list_studies(_: ExperimenterDep, session: ReaderDep) -> list[dict[str, Any]]:
    return [_summary(s) for s in studies.list_studies(session)]


@router.post("/studies", status_code=201)
def create_study(body: dict[str, Any], request: Request, _: ExperimenterDep) -> dict[str, Any]:
    config = _parse_config(body)
    with writing(request) as session:
        return _summary(studies.create_study(session, config))


@router.get("/studies/{name}")
def show_study(name: str, _: ExperimenterDep, session: ReaderDep) -> dict[str, Any]:
    return _summary(studies.get_study(session, name))


@router.put("/studies/{name}")
def update_study(
    name: str, body: dict[str, Any], request: Request, _: ExperimenterDep
) -> dict[str, Any]:
    config = _parse_config(body)
    with writing(request) as session:
        return _summary(studies.update_study(session, name, config))


@router.post("/studies/{name}/state")
def set_state(name: str, body: StateBody, request: Request, _: ExperimenterDep) -> dict[str, Any]:
    with writing(request) as session:
        return _summary(studies.set_state(session, name, body.state))


@router.get("/studies/{name}/links")
def links(name: str, request: Request, _: ExperimenterDep, session: ReaderDep) -> dict[str, str]:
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


@router.get("/studies/{name}/monitor")
def monitor(
    name: str, _: ExperimenterDep, session: ReaderDep,
    offset: Annotated[int, Query(ge=0)] = 0,
    limit: Annotated[int, Query(ge=1, le=monitoring.MAX_PAGE)] = monitoring.PAGE,
) -> dict[str, Any]:  # fmt: skip
    """Counts over every participant; ``people`` lists ``limit`` of them from ``offset``."""
    return monitoring.monitor(session, name, offset, limit)


@router.post("/studies/{name}/participants/{pid}/{action}")
def exclude_or_include(
    name: str, pid: int, action: Literal["exclude", "include"], body: ReasonBody, request: Request,
    _: ExperimenterDep,
) -> dict[str, Any]:  # fmt: skip
    """Exclude a participant from the analysis, or include them again; the reason is logged."""
    with writing(request) as session:
        p = monitoring.set_excluded(session, name, pid, action == "exclude", body.reason)
        return {"participant": p.id, "excluded": p.excluded}


@router.get("/studies/{name}/participants/{pid}/tracker")
def tracker(
    name: str, pid: int, request: Request, _: ExperimenterDep, session: ReaderDep
) -> dict[str, Any]:
    """The secret the lab's motion tracker presents to feed this participant's running drive.

    A new one for every drive; it is never shown on the participant's page.
    """
    p = monitoring.participant_in(session, name, pid)
    if not studies.version_config(session, p.study_id, p.study_version).in_person.tracker:
        raise Conflict(f"study {name!r} does not use a motion tracker (in_person.tracker)")
    running = request.app.state.drives.get(p.token)
    if running is None or running.tracker_secret is None:
        raise Conflict(f"no drive is running for participant {pid} on this server")
    return {
        "participant": p.id,
        "drive": running.index,
        "practice": running.practice,
        "secret": running.tracker_secret,
        "path": f"/ws/p/{p.token}/input?{urlencode({'secret': running.tracker_secret})}",
    }


@router.get("/studies/{name}/export/{table}")
def export(
    name: str, table: str, request: Request, _: ExperimenterDep, session: ReaderDep,
    format: Literal["csv", "json"] = "csv",
) -> StreamingResponse:  # fmt: skip
    if table not in exports.ROWS:
        raise Invalid(f"table must be one of {list(exports.ROWS)}")
    study = studies.get_study(session, name)  # 404 before the stream starts
    if table == "bonus" and studies.study_config(study).bonus is None:
        raise Invalid(f"study {name!r} has no bonus rate: set bonus.per_point in its configuration")

    def chunks():  # a session of its own: the request's closes when the route returns
        with request.app.state.readers() as s:
            yield from exports.stream(s, name, table, format)

    media = "text/csv" if format == "csv" else "application/json"
    filename = f"{name}-{table}.{format}"
    return StreamingResponse(
        chunks(),
        media_type=media,
        headers={"content-disposition": f'attachment; filename="{filename}"'},
    )
