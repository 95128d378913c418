"""Studies open at once, for tests about taking part rather than about launching.

A study is created as a draft and opens only when its exits have their own codes
(``server.store.studies.open_study``). Tests that are about participants open
theirs with the placeholder codes, as the demos do: nobody is paid by those codes.
"""

from __future__ import annotations

from sqlalchemy.orm import Session

from server.store import audit
from server.store.db import make_engine, session_factory, transaction
from server.store.models import Study
from server.store.studies import create_study, open_study
from server.study.config import EXITS, StudyConfig

# A code of the study's own for every exit, as a lab copies them from Prolific: a study
# with these opens through the API, the command line and the page.
OWN_CODES = {exit: {"code": f"C0DE-{exit.upper().replace('_', '-')}"} for exit in EXITS}


def create_open_study(
    session: Session, config: StudyConfig, actor: audit.Actor = audit.SYSTEM
) -> Study:
    """``create_study``, then opened as it is, placeholder codes and all."""
    create_study(session, config, actor)
    return open_study(session, config.name, actor, placeholders_ok=True)


def open_now(db_url: str, name: str) -> None:
    """Open a study made through the API (a draft), placeholder codes and all."""
    engine = make_engine(db_url)
    try:
        with transaction(session_factory(engine)) as session:
            open_study(session, name, placeholders_ok=True)
    finally:
        engine.dispose()
