"""``influence admin``: experimenter accounts (create, revoke, password, reset, disable, enable,
list, audit)."""

from __future__ import annotations

import argparse
import json
import sys

from server.cli.common import DEFAULT_URL, Subparsers, sessions


def _read_password(args: argparse.Namespace, prompt: str) -> str:
    if args.password_stdin:
        return sys.stdin.readline().rstrip("\n")
    import getpass

    return getpass.getpass(prompt)


def _cmd_admin(args: argparse.Namespace) -> int:
    from datetime import UTC, datetime

    from server.store import audit, auth
    from server.store.db import transaction

    actor = audit.command_line()
    now = datetime.now(UTC)
    action = args.admin_action
    if action == "password":
        # As the page does: the current password first, then the new one.
        current = _read_password(args, f"current password of {args.username}: ")
        new = _read_password(args, f"new password for {args.username}: ")
        n = auth.change_password(sessions(args.db), args.username, current, new, "cli",
                                 now=now, limit=auth.Limit(), actor=actor)  # fmt: skip
        print(f"password of {args.username!r} changed; {n} token(s) revoked")
        return 0
    if action == "create":
        password = _read_password(args, f"password for {args.username}: ")
    with transaction(sessions(args.db)) as session:
        if action == "create":
            auth.create_experimenter(session, args.username, password, args.admin, actor)
            print(f"{'admin' if args.admin else 'experimenter'} {args.username!r} created")
        elif action == "revoke":
            n = auth.revoke_all(session, args.username, now, actor)
            print(f"revoked {n} token(s) of {args.username!r}")
        elif action == "reset":
            temporary = auth.reset_password(session, args.username, actor, now)
            print(f"temporary password of {args.username!r} (it must be changed at the next "
                  f"sign-in; every token was revoked):\n{temporary}")  # fmt: skip
        elif action in ("disable", "enable"):
            auth.set_disabled(session, args.username, action == "disable", actor, now)
            print(f"{args.username!r} {action}d")
        elif action == "list":
            for a in auth.accounts(session):
                flags = [f for f, on in (("admin", a["admin"]), ("disabled", a["disabled"]),
                         ("must-change-password", a["must_change_password"])) if on]  # fmt: skip
                print(f"{a['username']:<24} {' '.join(flags)}".rstrip())
        else:  # audit
            print(json.dumps(audit.entries(session, None), indent=2))
    return 0


def register(sub: Subparsers) -> None:
    admin = sub.add_parser("admin", help="experimenter accounts")
    admin_sub = admin.add_subparsers(dest="admin_action", required=True)

    def account_command(name: str, about: str, username: bool = True) -> argparse.ArgumentParser:
        command = admin_sub.add_parser(name, help=about)
        command.add_argument("--db", default=DEFAULT_URL, help="database URL")
        if username:
            command.add_argument("--username", required=True)
        command.set_defaults(func=_cmd_admin)
        return command

    create = account_command("create", "create an experimenter account")
    create.add_argument(
        "--password-stdin", action="store_true", help="read the password from stdin"
    )
    create.add_argument(
        "--admin", action="store_true", help="an admin: creates accounts and studies, owns all"
    )
    account_command("revoke", "revoke every token of an account")
    password = account_command(
        "password", "change an account's password, given its current one (revokes its tokens)"
    )
    password.add_argument(
        "--password-stdin",
        action="store_true",
        help="read the current password, then the new one, a line each from stdin",
    )
    account_command(
        "reset",
        "give an account a temporary password (printed) that it must change at its next "
        "sign-in; revokes its tokens",
    )
    account_command("disable", "disable an account: no sign-in, every token revoked at once")
    account_command("enable", "enable a disabled account again (it signs in afresh)")
    account_command("list", "list the accounts: admin, disabled, must change password", False)
    account_command("audit", "the accounts' audit log (JSON, newest first)", False)
