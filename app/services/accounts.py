"""Console accounts: create, list and disable them, log in with rate limits, resolve a session.

Passwords are hashed with argon2id (argon2-cffi's defaults). A login session is a random token in
an HttpOnly cookie; the database keeps only its sha256. Refused logins are rows in
`login_failures`, counted over a sliding window per account and per client address: past the
limit, logins are refused without looking at the password until the window has moved on, so a
guesser learns nothing from a correct guess made during the lockout. Every function runs inside
the caller's transaction (`run_write` for the writes).
"""

from __future__ import annotations

import functools
import hashlib
import re
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from app.db import run_write
from app.errors import AppError, Conflict, InvalidInput, NotFound
from app.models import AdminSession, LoginFailure, User, utcnow
from app.security import new_secret

ROLES = ("admin", "researcher")
MIN_PASSWORD_LENGTH = 12
SESSION_LIFETIME = timedelta(hours=12)
_EMAIL = re.compile(r"^[^@\s]{1,64}@[^@\s]{1,189}$")
# argon2id with argon2-cffi's defaults (RFC 9106's low-memory choice). Tests may swap in a cheaper
# hasher; hashes record their own parameters, so every stored hash keeps verifying.
PASSWORD_HASHER = PasswordHasher()


@functools.cache
def _dummy_hash() -> str:
    """A hash to verify against when no account has the email, so that an unknown email costs
    what a wrong password does; made at the first login, not at import (~0.4 s of each start)."""
    return PASSWORD_HASHER.hash("explicable-no-such-account")


@dataclass(frozen=True)
class LoginPolicy:
    """How many refused logins a window allows, per account and per client address."""

    account_failures: int = 5
    address_failures: int = 20
    window: timedelta = timedelta(minutes=15)


@dataclass(frozen=True)
class UserView:
    id: int
    email: str
    role: str
    is_active: bool
    created_at: datetime
    last_login_at: datetime | None

    @property
    def is_admin(self) -> bool:
        return self.role == "admin"


@dataclass(frozen=True)
class LoginOutcome:
    """What a login attempt came to. `token` is set on success; `retry_after` (seconds) when the
    attempt was refused by a rate limit; otherwise the credentials were wrong."""

    user: UserView | None
    token: str | None = None
    retry_after: int | None = None


class LoginLocked(AppError):
    status_code = 429
    title = "Too many attempts"

    def __init__(self, retry_after: int) -> None:
        minutes = max(1, round(retry_after / 60))
        super().__init__(f"Too many refused logins. Try again in about {minutes} minute(s).")
        self.retry_after = retry_after


class LoginRefused(AppError):
    status_code = 401
    title = "Login refused"

    def default_message(self) -> str:
        return "Wrong email or password (or the account is disabled)."


def normalize_email(email: str) -> str:
    return email.strip().lower()


def _view(user: User) -> UserView:
    return UserView(user.id, user.email, user.role, user.is_active, user.created_at, user.last_login_at)


def _token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def check_password(password: str) -> None:
    if len(password) < MIN_PASSWORD_LENGTH:
        raise InvalidInput(f"The password must be at least {MIN_PASSWORD_LENGTH} characters long.")
    if len(password) > 1024:
        raise InvalidInput("The password must be at most 1024 characters long.")


def create_user(session: Session, *, email: str, password: str, role: str, now: datetime) -> UserView:
    """A new account; the email is its name (case-insensitive) and must be new."""
    address = normalize_email(email)
    if not _EMAIL.match(address):
        raise InvalidInput(f"{email!r} is not an email address.")
    if role not in ROLES:
        raise InvalidInput(f"The role must be admin or researcher, not {role!r}.")
    check_password(password)
    if session.scalar(select(User.id).where(User.email == address)) is not None:
        raise Conflict(f"An account {address} exists already.")
    user = User(email=address, password_hash=PASSWORD_HASHER.hash(password), role=role, is_active=True,
                created_at=now)
    session.add(user)
    session.flush()
    return _view(user)


def list_users(session: Session) -> list[UserView]:
    return [_view(u) for u in session.scalars(select(User).order_by(User.email))]


def has_active_admin(session: Session) -> bool:
    return session.scalar(select(User.id).where(User.role == "admin", User.is_active.is_(True)).limit(1)) is not None


def disable_user(session: Session, *, email: str, now: datetime) -> UserView:
    """Disable an account and end its sessions at once (idempotent)."""
    user = session.scalar(select(User).where(User.email == normalize_email(email)))
    if user is None:
        raise NotFound(f"There is no account {normalize_email(email)}.")
    if user.is_active:
        user.is_active = False
        user.disabled_at = now
    session.execute(delete(AdminSession).where(AdminSession.user_id == user.id))
    session.flush()
    return _view(user)


def _retry_after(session: Session, column: Any, value: str, limit: int, policy: LoginPolicy,
                 now: datetime) -> int | None:
    """Seconds until `value` may try again, or None while it is under the limit."""
    since = now - policy.window
    recent = session.scalars(select(LoginFailure.at).where(column == value, LoginFailure.at > since)
                             .order_by(LoginFailure.at.desc()).limit(limit)).all()
    if len(recent) < limit:
        return None
    # Free again once the oldest of the last `limit` failures has left the window.
    return max(1, int((recent[-1] + policy.window - now).total_seconds()) + 1)


def attempt_login(session: Session, *, email: str, password: str, address: str, now: datetime,
                  policy: LoginPolicy) -> LoginOutcome:
    """Check the rate limits, then the credentials; record a failure or open a session.

    Returns rather than raises, so that the caller's transaction commits the failure it records.
    """
    account = normalize_email(email)[:254]
    address = address[:64]
    waits = [w for w in (_retry_after(session, LoginFailure.email, account, policy.account_failures, policy, now),
                         _retry_after(session, LoginFailure.address, address, policy.address_failures, policy, now))
             if w is not None]
    if waits:
        return LoginOutcome(None, retry_after=max(waits))
    user = session.scalar(select(User).where(User.email == account))
    if not _verify(user.password_hash if user is not None else _dummy_hash(), password) or user is None \
            or not user.is_active:
        session.add(LoginFailure(email=account, address=address, at=now))
        session.flush()
        return LoginOutcome(None)
    if PASSWORD_HASHER.check_needs_rehash(user.password_hash):
        user.password_hash = PASSWORD_HASHER.hash(password)
    user.last_login_at = now
    token = new_secret()
    session.add(AdminSession(token_hash=_token_hash(token), user_id=user.id, created_at=now,
                             expires_at=now + SESSION_LIFETIME))
    session.execute(delete(AdminSession).where(AdminSession.user_id == user.id, AdminSession.expires_at < now))
    session.flush()
    return LoginOutcome(_view(user), token=token)


def _verify(password_hash: str, password: str) -> bool:
    try:
        return PASSWORD_HASHER.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def session_user(session: Session, *, token: str | None, now: datetime) -> UserView | None:
    """The active account a session token belongs to, or None (unknown, expired, disabled)."""
    if not token or len(token) > 200:
        return None
    user = session.scalar(
        select(User).join(AdminSession, AdminSession.user_id == User.id)
        .where(AdminSession.token_hash == _token_hash(token), AdminSession.expires_at > now,
               User.is_active.is_(True))
    )
    return _view(user) if user is not None else None


def logout(session: Session, *, token: str | None) -> None:
    if token:
        session.execute(delete(AdminSession).where(AdminSession.token_hash == _token_hash(token)))


# --- what the routes and the CLI call: each one transaction -------------------------------------


def login(session: Session, *, email: str, password: str, address: str, policy: LoginPolicy) -> LoginOutcome:
    """`attempt_login` in its own write transaction (a refusal is committed too)."""
    now = utcnow()
    return run_write(session, lambda s: attempt_login(s, email=email, password=password, address=address,
                                                      now=now, policy=policy))


def end_session(session: Session, *, token: str | None) -> None:
    run_write(session, lambda s: logout(s, token=token))
