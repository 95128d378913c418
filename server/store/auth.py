"""Experimenter accounts (scrypt-hashed passwords), bearer tokens and the sign-in limit.

A token is random and only its SHA-256 is stored: a copy of the database
(a backup, a dump) gives nobody a token that works. Tokens end
(``expires_at``) and can be revoked (signing out revokes the caller's).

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

from server.store.db import transaction
from server.store.errors import Invalid, NotFound, StoreError
from server.store.models import ApiToken, Experimenter, SignInAttempt

# scrypt's cost: 2**14 x 8 x 128 bytes = 16 MiB of memory per hash.
N, R, P = 2**14, 8, 1
TOKEN_PREFIX = "exp_"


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


def create_experimenter(
    session: Session, username: str, password: str, admin: bool = False
) -> Experimenter:
    if not username or len(username) > 100 or username != username.strip():
        raise Invalid("a username is 1 to 100 characters, without spaces around it")
    if len(password) < 10:
        raise Invalid("choose a password of at least 10 characters")
    if session.scalar(select(Experimenter.id).where(Experimenter.username == username)):
        raise Invalid(f"an experimenter named {username!r} exists already")
    person = Experimenter(username=username, password_hash=hash_password(password), is_admin=admin)
    session.add(person)
    session.flush()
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
) -> tuple[str, datetime]:
    """A new token and when it ends, for the right password; 401 otherwise, 429 past the limit.

    The password is checked outside any transaction: no lock is held for scrypt's time.
    """
    with transaction(sessions) as session:
        attempt = _admit(session, username, address, now, limit)
        person = session.scalar(select(Experimenter).where(Experimenter.username == username))
        stored, person_id = (person.password_hash, person.id) if person else (_NOBODY, None)
    matches = verify_password(password, stored)  # also for an unknown name: the same cost
    if person_id is None or not matches:
        raise Unauthorized("wrong username or password")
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
    return token, expires


def authenticate(session: Session, token: str | None, now: datetime) -> Caller:
    if not token:
        raise Unauthorized("sign in: this needs an experimenter's bearer token")
    row = session.scalar(select(ApiToken).where(ApiToken.token_hash == digest(token)))
    if row is None or row.revoked_at is not None:
        raise Unauthorized("this token is not an experimenter's (or it was revoked)")
    if _aware(row.expires_at) <= now:
        raise Unauthorized("this token has expired; sign in again")
    person = row.experimenter
    return Caller(id=person.id, username=person.username, is_admin=person.is_admin,
                  token_id=row.id)  # fmt: skip


def revoke_token(session: Session, token_id: int, now: datetime) -> None:
    session.execute(
        update(ApiToken)
        .where(ApiToken.id == token_id, ApiToken.revoked_at.is_(None))
        .values(revoked_at=now)
    )


def revoke_all(session: Session, username: str, now: datetime) -> int:
    """Revoke every token of an account still in use (a lost laptop, someone leaving)."""
    person = find_experimenter(session, username)
    result = session.execute(
        update(ApiToken)
        .where(ApiToken.experimenter_id == person.id, ApiToken.revoked_at.is_(None))
        .values(revoked_at=now)
    )
    return result.rowcount
