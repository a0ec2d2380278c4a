"""Form tokens (CSRF) and the random secrets participants carry in cookies.

A form token is `<issued unix seconds>.<HMAC-SHA256(secret, subject | issued)>`, where the subject
is the participant's session token (or, before consent, the browser's visitor nonce). A token
therefore works only for the session it was rendered for, only until it expires, and cannot be
made without the server's secret; it is stateless, so a second tab or a retry reuses it freely.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import secrets
import time

from app.errors import FormExpired, FormForged

TOKEN_BYTES = 32


def new_secret() -> str:
    """A fresh unguessable token (session tokens, visitor nonces)."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def _mac(secret_key: str, subject: str, issued: int) -> str:
    digest = hmac.new(secret_key.encode(), f"csrf|{subject}|{issued}".encode(), hashlib.sha256).digest()
    return base64.urlsafe_b64encode(digest).rstrip(b"=").decode()


def issue_form_token(secret_key: str, subject: str, *, now: float | None = None) -> str:
    issued = int(time.time() if now is None else now)
    return f"{issued}.{_mac(secret_key, subject, issued)}"


def check_form_token(
    secret_key: str, subject: str | None, token: str | None, *, max_age: int, now: float | None = None
) -> None:
    """Raise `FormForged` or `FormExpired` unless `token` was issued for `subject` recently."""
    if not subject or not token or "." not in token:
        raise FormForged()
    issued_text, _, mac = token.partition(".")
    if not issued_text.isdigit():
        raise FormForged()
    issued = int(issued_text)
    if not hmac.compare_digest(mac, _mac(secret_key, subject, issued)):
        raise FormForged()
    current = time.time() if now is None else now
    if issued > current + 60 or current - issued > max_age:
        raise FormExpired()


def anonymous_id(visitor: str) -> str:
    """A participant id for a visitor who came without PROLIFIC_PID: stable per browser, and not
    the cookie itself (exports must not leak a value that authenticates)."""
    return "anon-" + hashlib.sha256(f"anon|{visitor}".encode()).hexdigest()[:20]
