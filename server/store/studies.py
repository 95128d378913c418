"""Studies: creating, versioning, opening and closing, finding.

A study is created as a ``draft``: only its preview link starts anyone. It is
launched by opening it (``open_study``), which is refused while any of its
exits still has the code a new study starts with (Prolific would not know it),
and an open study takes no configuration that brings such a code back. From
then on it is open, paused or closed; it never becomes a draft again.
"""

from __future__ import annotations

import secrets

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.store import audit
from server.store.errors import Conflict, Invalid, NotFound, Unavailable
from server.store.models import STUDY_STATES, Condition, Event, Participant, Study, StudyVersion
from server.study.config import StudyConfig


def _conditions(config: StudyConfig, version: int) -> list[Condition]:
    return [Condition(name=c.name, version=version) for c in config.conditions]


def create_study(session: Session, config: StudyConfig, actor: audit.Actor = audit.SYSTEM) -> Study:
    """A new study, as a draft: participants are turned away until it is opened."""
    if session.scalar(select(Study.id).where(Study.name == config.name)) is not None:
        raise Invalid(f"a study named {config.name!r} exists already")
    data = config.model_dump(mode="json")
    study = Study(
        name=config.name, version=1, state="draft", arrivals=0,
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
    if study.state == "open":
        # Only the placeholders this change would bring: an open study keeps real codes.
        had = set(study_config(study).placeholder_exits())
        brought = [e for e in config.placeholder_exits() if e not in had]
        if brought:
            raise Conflict(
                f"study {name!r} is open, and this configuration gives {_exits(brought)} "
                "the placeholder code a new study starts with; set the study's own code "
                "(or pause the study first)",
                placeholder_exits=brought,
            )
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


def _exits(names: list[str]) -> str:
    words = [n.replace("_", " ") for n in names]
    return f"the {', '.join(words)} exit{'s' if len(words) > 1 else ''}"


def set_state(session: Session, name: str, state: str, actor: audit.Actor = audit.SYSTEM) -> Study:
    """Open, pause or close a study. Opening is ``open_study``'s (its codes are checked);
    a draft can be opened or closed (given up), and nothing becomes a draft again."""
    if state not in STUDY_STATES:
        raise Invalid(f"state must be one of {list(STUDY_STATES)}")
    if state == "open":
        return open_study(session, name, actor)
    study = get_study(session, name, for_update=True)
    if state == "draft" and study.state != "draft":
        raise Conflict(f"study {name!r} has been opened: it cannot become a draft again")
    if state == "paused" and study.state == "draft":
        raise Conflict(f"study {name!r} is a draft and takes no one yet: open it first")
    _change(session, study, state, actor)
    return study


def open_study(
    session: Session, name: str, actor: audit.Actor = audit.SYSTEM, *, placeholders_ok: bool = False
) -> Study:
    """Launch a draft (or reopen a paused or closed study): refused (409) while any exit
    the study uses still has the code a new study starts with.

    ``placeholders_ok`` is for the platform's own studies, never a lab's: the demos a
    newcomer tries, benchmarks and tests, whose participants are not paid by code.
    """
    study = get_study(session, name, for_update=True)
    placeholders = study_config(study).placeholder_exits()
    if placeholders and not placeholders_ok and study.state != "open":
        raise Conflict(
            f"study {name!r} cannot open: {_exits(placeholders)} still "
            f"{'use' if len(placeholders) > 1 else 'uses'} the placeholder code a new study "
            "starts with; set each to the code (or redirect) the recruiter gave you",
            placeholder_exits=placeholders,
        )
    _change(session, study, "open", actor)
    return study


def _change(session: Session, study: Study, state: str, actor: audit.Actor) -> None:
    if study.state != state:
        session.add(Event(study_id=study.id, kind=f"study-{state}", data={"from": study.state}))
        audit.record(session, actor, study.id, "state", before=study.state, after=state)
        study.state = state


def ensure_study(session: Session, config: StudyConfig) -> Study:
    """The demo study named in ``config``, created (and opened) if it does not exist yet.

    A demo is there to be tried at once, so it opens with the placeholder codes (its
    page still warns about them); a demo's state is left alone once it exists.
    """
    existing = session.scalar(select(Study).where(Study.name == config.name))
    if existing is not None:
        return existing
    create_study(session, config)
    return open_study(session, config.name, placeholders_ok=True)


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
    # Paused or not yet open: no exit, the person may come back; closed or full: "full".
    exit = None if reason in ("paused", "draft") else config.full.model_dump()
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
