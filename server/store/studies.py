"""Creating and finding studies."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.store.errors import Closed, NotFound
from server.store.models import Condition, Event, Study
from server.study.config import StudyConfig


def create_study(session: Session, config: StudyConfig) -> Study:
    study = Study(
        name=config.name,
        version=1,
        config=config.model_dump(mode="json"),
        state="open",
        seed=config.seed,
        arrivals=0,
    )
    study.conditions = [
        Condition(name=c.name, planner=c.planner, params=c.params) for c in config.conditions
    ]
    session.add(study)
    session.flush()
    session.add(Event(study_id=study.id, kind="study-created", data={"version": 1}))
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


def require_open(study: Study) -> None:
    if study.state != "open":
        raise Closed(f"study {study.name!r} is {study.state}; it is not taking participants")


def study_config(study: Study) -> StudyConfig:
    return StudyConfig.model_validate(study.config)
