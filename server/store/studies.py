"""Studies: creating, versioning, opening and closing, finding."""

from __future__ import annotations

import secrets

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.store import audit
from server.store.errors import Invalid, NotFound, Unavailable
from server.store.models import STUDY_STATES, Condition, Event, Participant, Study, StudyVersion
from server.study.config import StudyConfig


def _conditions(config: StudyConfig, version: int) -> list[Condition]:
    return [Condition(name=c.name, version=version) for c in config.conditions]


def create_study(session: Session, config: StudyConfig, actor: audit.Actor = audit.SYSTEM) -> Study:
    if session.scalar(select(Study.id).where(Study.name == config.name)) is not None:
        raise Invalid(f"a study named {config.name!r} exists already")
    data = config.model_dump(mode="json")
    study = Study(
        name=config.name, version=1, state="open", arrivals=0,
        preview_key=secrets.token_urlsafe(16), pseudonym_key=secrets.token_hex(32),
    )  # fmt: skip
    study.conditions = _conditions(config, 1)
    study.versions = [StudyVersion(version=1, config=data)]
    session.add(study)
    session.flush()
    session.add(Event(study_id=study.id, kind="study-created", data={"version": 1}))
    audit.record(session, actor, study.id, "study-created", version=1)
    return study


def update_study(
    session: Session, name: str, config: StudyConfig, actor: audit.Actor = audit.SYSTEM
) -> Study:
    """Replace the configuration; once anyone has started, as a new version.

    Participants keep the version (schedule, conditions, questions) they
    started with; new arrivals get the new one.
    """
    study = get_study(session, name, for_update=True)
    if config.name != name:
        raise Invalid("a study's name cannot change; create a new study instead")
    data = config.model_dump(mode="json")
    started = session.scalar(
        select(func.count()).select_from(Participant)
        .where(Participant.study_id == study.id, ~Participant.preview)
    )  # fmt: skip
    if started:
        study.version += 1
        study.versions.append(StudyVersion(version=study.version, config=data))
        study.conditions.extend(_conditions(config, study.version))
    else:
        _current(study).config = data
        for c in study.conditions_of(study.version):
            session.delete(c)
        session.flush()
        study.conditions.extend(_conditions(config, study.version))
    session.add(Event(study_id=study.id, kind="study-updated", data={"version": study.version}))
    audit.record(session, actor, study.id, "config-updated", version=study.version)
    return study


def set_state(session: Session, name: str, state: str, actor: audit.Actor = audit.SYSTEM) -> Study:
    if state not in STUDY_STATES:
        raise Invalid(f"state must be one of {list(STUDY_STATES)}")
    study = get_study(session, name, for_update=True)
    if study.state != state:
        session.add(Event(study_id=study.id, kind=f"study-{state}", data={"from": study.state}))
        audit.record(session, actor, study.id, "state", before=study.state, after=state)
        study.state = state
    return study


def ensure_study(session: Session, config: StudyConfig) -> Study:
    """The study named in ``config``, created if it does not exist yet."""
    existing = session.scalar(select(Study).where(Study.name == config.name))
    return existing or create_study(session, config)


def get_study(session: Session, name: str, for_update: bool = False) -> Study:
    stmt = select(Study).where(Study.name == name)
    if for_update:
        stmt = stmt.with_for_update()
    study = session.scalar(stmt)
    if study is None:
        raise NotFound(f"no study named {name!r}")
    return study


def list_studies(session: Session) -> list[Study]:
    return list(session.scalars(select(Study).order_by(Study.id)))


def unavailable(study: Study, reason: str) -> Unavailable:
    """Why ``study`` takes no one, with the exit the person gets (none while paused)."""
    config = study_config(study)
    exit = None if reason == "paused" else config.full.model_dump()
    return Unavailable(getattr(config.texts, f"{reason}_text"), reason, exit)


def require_open(study: Study) -> None:
    if study.state != "open":
        raise unavailable(study, study.state)


def _current(study: Study) -> StudyVersion:
    return next(v for v in study.versions if v.version == study.version)


def study_config(study: Study) -> StudyConfig:
    """The study's current configuration (its newest version; participants keep theirs)."""
    return StudyConfig.model_validate(_current(study).config)


def version_config(session: Session, study_id: int, version: int) -> StudyConfig:
    row = session.scalar(
        select(StudyVersion).where(
            StudyVersion.study_id == study_id, StudyVersion.version == version
        )
    )
    return StudyConfig.model_validate(row.config)
