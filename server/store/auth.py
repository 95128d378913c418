"""Experimenter accounts (scrypt-hashed passwords), bearer tokens and the sign-in limit.

A token is random and only its SHA-256 is stored: a copy of the database
(a backup, a dump) gives nobody a token that works. Tokens end
(``expires_at``) and can be revoked (signing out revokes the caller's).

An account changes its own password (knowing the current one); an admin's
reset gives it a temporary one and marks it ``must_change_password``, and
until it has chosen its own it may do nothing else. A disabled account signs
in nowhere, and disabling it revokes every token it has at once. Each of
these is written to the audit log, without a study.

Every sign-in attempt is written down *before* its password is checked and
taken off again when the password matches, so at most ``limit`` guesses per
account and per address run within the window, however many arrive at once:
scrypt's 16 MiB per check cannot be turned into a denial of service.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import math
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import delete, func, select, update
from sqlalchemy.orm import Session, sessionmaker

from server.store import audit
from server.store.db import transaction
from server.store.errors import Conflict, Forbidden, Invalid, NotFound, StoreError
from server.store.models import ApiToken, Experimenter, SignInAttempt

# scrypt's cost: 2**14 x 8 x 128 bytes = 16 MiB of memory per hash.
N, R, P = 2**14, 8, 1
TOKEN_PREFIX = "exp_"
# A new password's length, in characters. The cap keeps what scrypt is given bounded
# (a megabyte "password" is no one's); sign-in accepts up to SIGN_IN_MAX, so passwords
# set before this cap existed (the API allowed 1000) still sign in.
MIN_PASSWORD, MAX_PASSWORD = 10, 256
SIGN_IN_MAX = 1000


class Unauthorized(StoreError):
    status = 401


class TooManyAttempts(StoreError):
    status = 429

    def __init__(self, message: str, retry_after: int) -> None:
        super().__init__(message)
        self.retry_after = retry_after


@dataclass(frozen=True)
class Caller:
    """The signed-in experimenter of a request, and the token they came with."""

    id: int
    username: str
    is_admin: bool
    token_id: int
    # Signed in with an admin's temporary password: only a password change is allowed.
    must_change_password: bool = False


@dataclass(frozen=True)
class Limit:
    failures: int = 5
    window_s: int = 60


def _aware(ts: datetime) -> datetime:
    # SQLite gives stored times back without their zone; every stored time is UTC.
    return ts if ts.tzinfo else ts.replace(tzinfo=UTC)


def hash_password(password: str) -> str:
    salt = secrets.token_bytes(16)
    digest = hashlib.scrypt(password.encode(), salt=salt, n=N, r=R, p=P, dklen=32)
    enc = base64.b64encode
    return f"scrypt${N}${R}${P}${enc(salt).decode()}${enc(digest).decode()}"


def verify_password(password: str, stored: str) -> bool:
    try:
        kind, n, r, p, salt, digest = stored.split("$")
    except ValueError:
        return False
    if kind != "scrypt":
        return False
    got = hashlib.scrypt(
        password.encode(), salt=base64.b64decode(salt), n=int(n), r=int(r), p=int(p), dklen=32
    )
    return hmac.compare_digest(got, base64.b64decode(digest))


def check_new_password(password: str) -> None:
    if len(password) < MIN_PASSWORD:
        raise Invalid(f"choose a password of at least {MIN_PASSWORD} characters")
    if len(password) > MAX_PASSWORD:
        raise Invalid(f"choose a password of at most {MAX_PASSWORD} characters")


def create_experimenter(
    session: Session,
    username: str,
    password: str,
    admin: bool = False,
    actor: audit.Actor = audit.SYSTEM,
) -> Experimenter:
    if not username or len(username) > 100 or username != username.strip():
        raise Invalid("a username is 1 to 100 characters, without spaces around it")
    check_new_password(password)
    if session.scalar(select(Experimenter.id).where(Experimenter.username == username)):
        raise Invalid(f"an experimenter named {username!r} exists already")
    person = Experimenter(username=username, password_hash=hash_password(password), is_admin=admin)
    session.add(person)
    session.flush()
    audit.record(session, actor, None, "account-created", username=username, admin=admin)
    return person


def find_experimenter(session: Session, username: str) -> Experimenter:
    person = session.scalar(select(Experimenter).where(Experimenter.username == username))
    if person is None:
        raise NotFound(f"no experimenter named {username!r}")
    return person


def digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


# Checked against when the username is unknown, so that it costs the same scrypt as a
# known one: a quick "no" would tell anyone which usernames exist.
_NOBODY = hash_password(secrets.token_urlsafe(16))


def _admit(session: Session, username: str, address: str, now: datetime, limit: Limit) -> int:
    """Write the attempt down, or refuse it (429) if its account or address is at the limit."""
    since = now - timedelta(seconds=limit.window_s)
    session.execute(delete(SignInAttempt).where(SignInAttempt.at <= since))
    retry = 0
    for column, value in ((SignInAttempt.username, username), (SignInAttempt.address, address)):
        n, oldest = session.execute(
            select(func.count(), func.min(SignInAttempt.at)).where(column == value)
        ).one()
        if n >= limit.failures:
            wait = (_aware(oldest) + timedelta(seconds=limit.window_s) - now).total_seconds()
            retry = max(retry, math.ceil(wait), 1)
    if retry:
        raise TooManyAttempts(
            f"too many failed sign-ins; try again in {retry} s", retry_after=retry
        )
    attempt = SignInAttempt(username=username, address=address, at=now)
    session.add(attempt)
    session.flush()
    return attempt.id


def sign_in(
    sessions: sessionmaker[Session],
    username: str,
    password: str,
    address: str,
    *,
    now: datetime,
    lifetime: timedelta,
    limit: Limit,
) -> tuple[str, datetime, bool]:
    """A new token, when it ends and whether the account must change its password first,
    for the right password; 401 otherwise (and for a disabled account), 429 past the limit.

    The password is checked outside any transaction: no lock is held for scrypt's time.
    """
    with transaction(sessions) as session:
        attempt = _admit(session, username, address, now, limit)
        person = session.scalar(select(Experimenter).where(Experimenter.username == username))
        stored, person_id = (person.password_hash, person.id) if person else (_NOBODY, None)
        disabled = person is not None and person.disabled_at is not None
        must_change = person is not None and person.must_change_password
    matches = verify_password(password, stored)  # also for an unknown name: the same cost
    if person_id is None or not matches:
        raise Unauthorized("wrong username or password")
    if disabled:  # said only to whoever knows the password: it tells no one else anything
        raise Unauthorized("this account is disabled; an admin can enable it again")
    token = TOKEN_PREFIX + secrets.token_urlsafe(32)
    expires = now + lifetime
    with transaction(sessions) as session:
        session.execute(delete(SignInAttempt).where(SignInAttempt.id == attempt))
        session.add(
            ApiToken(
                experimenter_id=person_id, token_hash=digest(token), created_at=now,
                expires_at=expires,
            )
        )  # fmt: skip
    return token, expires, must_change


def authenticate(session: Session, token: str | None, now: datetime) -> Caller:
    if not token:
        raise Unauthorized("sign in: this needs an experimenter's bearer token")
    row = session.scalar(select(ApiToken).where(ApiToken.token_hash == digest(token)))
    if row is not None and row.experimenter.disabled_at is not None:
        raise Unauthorized("this account is disabled; an admin can enable it again")
    if row is None or row.revoked_at is not None:
        raise Unauthorized("this token is not an experimenter's (or it was revoked)")
    if _aware(row.expires_at) <= now:
        raise Unauthorized("this token has expired; sign in again")
    person = row.experimenter
    return Caller(id=person.id, username=person.username, is_admin=person.is_admin,
                  token_id=row.id, must_change_password=person.must_change_password)  # fmt: skip


PASSWORD_CHANGE_REQUIRED = "password-change-required"


def require_own_password(caller: Caller) -> Caller:
    """The caller, unless an admin's reset left them a password to change first (403)."""
    if caller.must_change_password:
        raise Forbidden(
            "an admin reset this account's password: choose a new one (POST "
            "/api/admin/password) before doing anything else",
            reason=PASSWORD_CHANGE_REQUIRED,
        )
    return caller


def revoke_token(session: Session, token_id: int, now: datetime) -> None:
    session.execute(
        update(ApiToken)
        .where(ApiToken.id == token_id, ApiToken.revoked_at.is_(None))
        .values(revoked_at=now)
    )


def _revoke_tokens(session: Session, person_id: int, now: datetime, keep: int | None = None) -> int:
    live = (ApiToken.experimenter_id == person_id, ApiToken.revoked_at.is_(None))
    if keep is not None:
        live = (*live, ApiToken.id != keep)
    return session.execute(update(ApiToken).where(*live).values(revoked_at=now)).rowcount


def revoke_all(
    session: Session, username: str, now: datetime, actor: audit.Actor = audit.SYSTEM
) -> int:
    """Revoke every token of an account still in use (a lost laptop, someone leaving)."""
    person = find_experimenter(session, username)
    n = _revoke_tokens(session, person.id, now)
    audit.record(session, actor, None, "tokens-revoked", username=username, tokens=n)
    return n


def change_password(
    sessions: sessionmaker[Session],
    username: str,
    current: str,
    new: str,
    address: str,
    *,
    now: datetime,
    limit: Limit,
    actor: audit.Actor,
    keep_token: int | None = None,
) -> int:
    """Set an account's password, given its current one; returns the number of its tokens
    revoked: every one but ``keep_token`` (the caller's own), so every other session
    signs in again, with the new password.

    Wrong current passwords count toward the sign-in limit (429 past it), so a stolen
    token cannot be used to guess the password. Both hashes are made outside any
    transaction, as at sign-in.
    """
    check_new_password(new)
    if new == current:
        raise Invalid("choose a new password, not the current one")
    with transaction(sessions) as session:
        attempt = _admit(session, username, address, now, limit)
        stored = session.scalar(
            select(Experimenter.password_hash).where(Experimenter.username == username)
        )
    if not verify_password(current, stored or _NOBODY):
        raise Forbidden("the current password is not right; the password was not changed")
    hashed = hash_password(new)
    with transaction(sessions) as session:
        session.execute(delete(SignInAttempt).where(SignInAttempt.id == attempt))
        person = session.scalar(
            select(Experimenter).where(Experimenter.username == username).with_for_update()
        )
        if person is None or person.disabled_at is not None:
            raise Unauthorized("this account is disabled; an admin can enable it again")
        reset = person.must_change_password
        person.password_hash = hashed
        person.must_change_password = False
        n = _revoke_tokens(session, person.id, now, keep=keep_token)
        audit.record(session, actor, None, "password-changed", username=username,
                     after_reset=reset, tokens_revoked=n)  # fmt: skip
    return n


def reset_password(session: Session, username: str, actor: audit.Actor, now: datetime) -> str:
    """Give the account a temporary password (returned, to be passed on out of band) that
    must be changed at its next sign-in; every token it has is revoked."""
    person = find_experimenter(session, username)
    if actor.id is not None and actor.id == person.id:
        raise Conflict("change your own password instead of resetting it")
    temporary = secrets.token_urlsafe(12)  # 16 characters, 96 random bits
    person.password_hash = hash_password(temporary)
    person.must_change_password = True
    n = _revoke_tokens(session, person.id, now)
    audit.record(session, actor, None, "password-reset", username=username, tokens_revoked=n)
    return temporary


def _enabled_admins(session: Session) -> int:
    return session.scalar(
        select(func.count())
        .select_from(Experimenter)
        .where(Experimenter.is_admin, Experimenter.disabled_at.is_(None))
    )


def set_disabled(
    session: Session, username: str, disabled: bool, actor: audit.Actor, now: datetime
) -> Experimenter:
    """Disable an account (no sign-in; its tokens revoked at once) or enable it again
    (its old tokens stay revoked: it signs in afresh)."""
    person = find_experimenter(session, username)
    if (person.disabled_at is not None) == disabled:
        return person  # already so: nothing changes, nothing to record
    if disabled:
        if actor.id is not None and actor.id == person.id:
            raise Conflict("you cannot disable your own account; ask another admin")
        if person.is_admin and _enabled_admins(session) == 1:
            raise Conflict(f"{username!r} is the only enabled admin; make another admin first")
        person.disabled_at = now
        n = _revoke_tokens(session, person.id, now)
        audit.record(session, actor, None, "account-disabled", username=username,
                     tokens_revoked=n)  # fmt: skip
    else:
        person.disabled_at = None
        audit.record(session, actor, None, "account-enabled", username=username)
    return person


def account_row(p: Experimenter) -> dict[str, object]:
    return {"username": p.username, "admin": p.is_admin, "disabled": p.disabled_at is not None,
            "must_change_password": p.must_change_password,
            "created_at": p.created_at.isoformat()}  # fmt: skip


def accounts(session: Session) -> list[dict[str, object]]:
    people = session.scalars(select(Experimenter).order_by(Experimenter.username))
    return [account_row(p) for p in people]
