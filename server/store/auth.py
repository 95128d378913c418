"""Experimenter accounts (scrypt-hashed passwords) and bearer tokens (stored as SHA-256)."""

from __future__ import annotations

import base64
import hashlib
import hmac
import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.store.errors import Invalid, StoreError
from server.store.models import ApiToken, Experimenter

# scrypt's cost: 2**14 x 8 x 128 bytes = 16 MiB of memory per hash.
N, R, P = 2**14, 8, 1


class Unauthorized(StoreError):
    status = 401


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


def create_experimenter(session: Session, username: str, password: str) -> Experimenter:
    if len(password) < 10:
        raise Invalid("choose a password of at least 10 characters")
    if session.scalar(select(Experimenter.id).where(Experimenter.username == username)):
        raise Invalid(f"an experimenter named {username!r} exists already")
    person = Experimenter(username=username, password_hash=hash_password(password))
    session.add(person)
    session.flush()
    return person


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


# Checked against when the username is unknown, so that it costs the same scrypt as a
# known one: a quick "no" would tell anyone which usernames exist.
_NOBODY = hash_password(secrets.token_urlsafe(16))


def issue_token(session: Session, username: str, password: str) -> str:
    person = session.scalar(select(Experimenter).where(Experimenter.username == username))
    matches = verify_password(password, person.password_hash if person else _NOBODY)
    if person is None or not matches:
        raise Unauthorized("wrong username or password")
    token = "exp_" + secrets.token_urlsafe(32)
    session.add(ApiToken(experimenter_id=person.id, token_hash=_digest(token)))
    return token


def authenticate(session: Session, token: str | None) -> Experimenter:
    if not token:
        raise Unauthorized("sign in: this needs an experimenter's bearer token")
    row = session.scalar(select(ApiToken).where(ApiToken.token_hash == _digest(token)))
    if row is None:
        raise Unauthorized("this token is not an experimenter's (or it was revoked)")
    return row.experimenter
