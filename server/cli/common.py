"""What the command families share: the default database, sessions, name lists."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING, Any, TypeAlias

if TYPE_CHECKING:
    from sqlalchemy.orm import Session, sessionmaker

DEFAULT_URL = "sqlite:///influence.db"
# argparse's type for ``add_subparsers``' result (private in typeshed's name).
Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"


class Choices:
    """A registry's names (and ``extra`` ones) as argparse ``choices``, looked up only
    when argparse checks a value or prints them: most commands never need the import
    behind a registry, and a name registered since (a lab's own scenario) is a choice."""

    def __init__(self, names: Callable[[], Iterable[str]], *extra: str) -> None:
        self._names, self._extra = names, extra

    def names(self) -> list[str]:
        return [*self._names(), *self._extra]

    def __contains__(self, value: object) -> bool:
        return value in self.names()

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())


def scenario_names() -> list[str]:
    from server.sim import scenarios

    return scenarios.names()


def sessions(url: str) -> sessionmaker[Session]:
    """A session factory on ``url``'s database, migrated to the newest schema first."""
    from server.store.db import make_engine, migrate, session_factory

    migrate(url)
    return session_factory(make_engine(url))


def names(text: str) -> list[str]:
    return [n.strip() for n in text.split(",") if n.strip()]


def study_config(text: str) -> Any:
    """A study configuration from a JSON file, or a ready study's name (demo, demo-driving)."""
    from pathlib import Path

    from server.study.config import StudyConfig
    from server.study.presets import DEMOS

    named = {c.name: c for c in DEMOS}
    if text in named:
        return named[text]
    path = Path(text)
    if not path.is_file():
        raise ValueError(f"--study {text}: no such file, nor a ready study ({', '.join(named)})")
    return StudyConfig.model_validate_json(path.read_text())
