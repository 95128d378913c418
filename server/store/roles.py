"""Who may do what in which study: viewer < editor < owner; admins act as owners everywhere.

- viewer: monitor and export, with recruitment ids as the study's pseudonyms;
- editor: and configure, open / pause / close, exclude, read a drive's tracker secret, see
  the raw recruitment ids on the monitor (to find the person a recruiter's message is about);
- owner: and collaborators, the audit log, deletion on request, raw-id exports (the
  export rule itself is ``server.store.exports.authorize``).
"""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.store import audit
from server.store.auth import Caller, find_experimenter
from server.store.errors import Conflict, Forbidden, Invalid
from server.store.models import ROLES, Experimenter, Study, StudyRole
from server.store.studies import get_study

# The least role that sees raw recruitment ids on the monitor (a viewer sees pseudonyms).
RAW_IDS_ON_MONITOR = "editor"
# The least role that exports raw recruitment ids (and the tables made of them, the bonus).
RAW_IDS_IN_EXPORTS = "owner"


def rank(role: str | None) -> int:
    return -1 if role is None else ROLES.index(role)


def at_least(role: str | None, minimum: str) -> bool:
    return rank(role) >= rank(minimum)


def role_of(session: Session, caller: Caller, study: Study) -> str | None:
    if caller.is_admin:
        return "owner"
    return session.scalar(
        select(StudyRole.role).where(
            StudyRole.study_id == study.id, StudyRole.experimenter_id == caller.id
        )
    )


def require(session: Session, caller: Caller, name: str, minimum: str) -> tuple[Study, str]:
    """The study and the caller's role in it, if at least ``minimum``; else 403.

    Without any role the answer is 403 whether or not the study exists, so an
    account cannot find out which study names are in use.
    """
    if caller.is_admin:
        return get_study(session, name), "owner"
    study = session.scalar(select(Study).where(Study.name == name))
    role = None if study is None else role_of(session, caller, study)
    if study is None or rank(role) < rank(minimum):
        has = f"you are {role}" if role else "you have no role"
        raise Forbidden(f"this needs the {minimum} role in study {name!r}; {has} there")
    return study, role  # type: ignore[return-value]


def visible_studies(session: Session, caller: Caller) -> list[tuple[Study, str]]:
    if caller.is_admin:
        return [(s, "owner") for s in session.scalars(select(Study).order_by(Study.id))]
    rows = session.execute(
        select(Study, StudyRole.role)
        .join(StudyRole, StudyRole.study_id == Study.id)
        .where(StudyRole.experimenter_id == caller.id)
        .order_by(Study.id)
    )
    return [(s, r) for s, r in rows]


def collaborators(session: Session, study: Study) -> list[dict[str, str]]:
    rows = session.execute(
        select(Experimenter.username, StudyRole.role)
        .join(StudyRole, StudyRole.experimenter_id == Experimenter.id)
        .where(StudyRole.study_id == study.id)
        .order_by(Experimenter.username)
    )
    return [{"username": u, "role": r} for u, r in rows]


def _owners(session: Session, study: Study) -> int:
    return session.scalar(
        select(func.count())
        .select_from(StudyRole)
        .where(StudyRole.study_id == study.id, StudyRole.role == "owner")
    )


def set_role(
    session: Session, study: Study, username: str, role: str, actor: audit.Actor
) -> dict[str, str]:
    """Give ``username`` ``role`` in the study (adding them, or changing their role)."""
    if role not in ROLES:
        raise Invalid(f"role must be one of {list(ROLES)}")
    person = find_experimenter(session, username)
    row = session.scalar(
        select(StudyRole).where(
            StudyRole.study_id == study.id, StudyRole.experimenter_id == person.id
        )
    )
    before = None if row is None else row.role
    if before == role:
        return {"username": username, "role": role}
    if before == "owner" and _owners(session, study) == 1:
        raise Conflict(f"{username!r} is the study's only owner; make someone else owner first")
    if row is None:
        session.add(StudyRole(study_id=study.id, experimenter_id=person.id, role=role))
    else:
        row.role = role
    audit.record(session, actor, study.id, "collaborator-set", username=username,
                 role=role, before=before)  # fmt: skip
    return {"username": username, "role": role}


def remove(session: Session, study: Study, username: str, actor: audit.Actor) -> None:
    person = find_experimenter(session, username)
    row = session.scalar(
        select(StudyRole).where(
            StudyRole.study_id == study.id, StudyRole.experimenter_id == person.id
        )
    )
    if row is None:
        raise Invalid(f"{username!r} has no role in study {study.name!r}")
    if row.role == "owner" and _owners(session, study) == 1:
        raise Conflict(f"{username!r} is the study's only owner; make someone else owner first")
    session.delete(row)
    audit.record(session, actor, study.id, "collaborator-removed", username=username,
                 before=row.role)  # fmt: skip


def make_owner(session: Session, study: Study, actor: audit.Actor) -> None:
    """The account that creates a study owns it."""
    session.add(StudyRole(study_id=study.id, experimenter_id=actor.id, role="owner"))
    audit.record(session, actor, study.id, "collaborator-set", username=actor.name,
                 role="owner", before=None)  # fmt: skip
