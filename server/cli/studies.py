"""``influence study``: create, update, list, show, open, pause and close studies; their
collaborators and audit log; deleting a participant's data. One subcommand each, with only
its own options."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

from server.cli.common import DEFAULT_URL, Subparsers, sessions

STATES = {"open": "open", "pause": "paused", "close": "closed"}


def _in_transaction(
    run: Callable[[Any, argparse.Namespace, Any], int | None],
) -> Callable[[argparse.Namespace], int]:
    """A handler run in one transaction on ``--db``, given the session, the arguments and
    the command line's audit actor."""

    def handler(args: argparse.Namespace) -> int:
        from server.store import audit
        from server.store.db import transaction

        with transaction(sessions(args.db)) as session:
            return run(session, args, audit.command_line()) or 0

    return handler


def _show(session: Any, study: Any) -> None:
    from server.store import studies

    config = studies.study_config(study).model_dump(mode="json")
    print(json.dumps({"name": study.name, "version": study.version, "state": study.state,
                      "config": config}, indent=2))  # fmt: skip


def _config(path: str) -> Any:
    """The configuration document at ``path``, or None after printing why it is invalid."""
    from pydantic import ValidationError

    from server.study.config import StudyConfig, validation_errors

    try:
        with open(path) as f:
            return StudyConfig.model_validate_json(f.read())
    except ValidationError as exc:
        for e in validation_errors(exc):
            print(f"error: {e['field'] or 'config'}: {e['message']}", file=sys.stderr)
        return None


def _list(session: Any, args: argparse.Namespace, actor: Any) -> int:
    from server.store import studies

    for s in studies.list_studies(session):
        print(f"{s.name:<24} v{s.version:<3} {s.state}")
    return 0


def _create(session: Any, args: argparse.Namespace, actor: Any) -> int:
    from server.store import roles, studies

    config = _config(args.config)
    if config is None:
        return 2
    study = studies.create_study(session, config, actor)
    if args.owner:
        roles.set_role(session, study, args.owner, "owner", actor)
    print(f"note: {study.name!r} is a draft and turns participants away until "
          f"`influence study open {study.name}`, which needs each exit's own code",
          file=sys.stderr)  # fmt: skip
    _show(session, study)
    return 0


def _update(session: Any, args: argparse.Namespace, actor: Any) -> int:
    from server.store import studies

    config = _config(args.config)
    if config is None:
        return 2
    _show(session, studies.update_study(session, args.name or config.name, config, actor))
    return 0


def _show_one(session: Any, args: argparse.Namespace, actor: Any) -> int:
    from server.store import studies

    _show(session, studies.get_study(session, args.name))
    return 0


def _set_state(session: Any, args: argparse.Namespace, actor: Any) -> int:
    from server.store import studies

    _show(session, studies.set_state(session, args.name, STATES[args.study_action], actor))
    return 0


def _collaborators(session: Any, args: argparse.Namespace, actor: Any) -> int:
    from server.store import roles, studies

    study = studies.get_study(session, args.name)
    if args.add:
        username, _, role = args.add.partition("=")
        roles.set_role(session, study, username, role or "viewer", actor)
    if args.remove:
        roles.remove(session, study, args.remove, actor)
    print(json.dumps(roles.collaborators(session, study), indent=2))
    return 0


def _audit(session: Any, args: argparse.Namespace, actor: Any) -> int:
    from server.store import audit, studies

    study = studies.get_study(session, args.name)
    print(json.dumps(audit.entries(session, study.id), indent=2))
    return 0


def _delete_participant(session: Any, args: argparse.Namespace, actor: Any) -> int:
    from server.store import deletion

    if not args.yes:
        print("error: deleting a participant's data cannot be undone; add --yes to confirm",
              file=sys.stderr)  # fmt: skip
        return 2
    removed = deletion.delete_participant(
        session, args.name, external_id=args.external_id, token=args.token, actor=actor
    )
    print(json.dumps(removed))
    return 0


def register(sub: Subparsers) -> None:
    study = sub.add_parser(
        "study",
        help="create, update, list, show, open, pause or close studies; collaborators, the "
        "audit log, deleting a participant's data",
    )
    actions = study.add_subparsers(dest="study_action", metavar="ACTION", required=True)

    def action(
        name: str, about: str, run: Callable[[Any, argparse.Namespace, Any], int | None],
        named: bool = True,
    ) -> argparse.ArgumentParser:  # fmt: skip
        """A subcommand with ``--db`` and, when ``named``, the study's name."""
        command = actions.add_parser(name, help=about)
        if named:
            command.add_argument("name", help="study name")
        command.add_argument("--db", default=DEFAULT_URL, help="database URL")
        command.set_defaults(func=_in_transaction(run))
        return command

    action("list", "every study: name, version, state", _list, named=False)
    create = actions.add_parser("create", help="create a study (a draft) from a configuration")
    create.add_argument("--db", default=DEFAULT_URL, help="database URL")
    create.add_argument("--config", required=True, help="configuration document (JSON)")
    create.add_argument("--owner", help="the account that owns the new study")
    create.set_defaults(func=_in_transaction(_create))
    update = actions.add_parser("update", help="a new version of a study's configuration")
    update.add_argument("name", nargs="?", help="study name (default: the configuration's)")
    update.add_argument("--db", default=DEFAULT_URL, help="database URL")
    update.add_argument("--config", required=True, help="configuration document (JSON)")
    update.set_defaults(func=_in_transaction(_update))
    action("show", "a study's state and configuration (JSON)", _show_one)
    action("open", "open a study to participants (each exit needs its own code)", _set_state)
    action("pause", "take no new participants for now (open reopens it)", _set_state)
    action("close", "close a study for good: its link answers with the full exit", _set_state)
    collaborators = action("collaborators", "list, give or take roles in a study", _collaborators)
    collaborators.add_argument(
        "--add", metavar="USER=ROLE", help="give USER a role (owner, editor, viewer)"
    )
    collaborators.add_argument("--remove", metavar="USER", help="take USER's role away")
    action("audit", "a study's audit log (JSON, newest first)", _audit)
    delete = action("delete-participant", "delete one participant's data", _delete_participant)
    delete.add_argument("--external-id", help="prolific:ID, mturk:ID or the ID")
    delete.add_argument(
        "--token", help="the participant's token instead (--token=T if T starts with -)"
    )
    delete.add_argument("--yes", action="store_true", help="confirm it: it cannot be undone")
