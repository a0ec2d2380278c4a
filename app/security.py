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


# Resume codes avoid look-alike characters (0/O, 1/I/L): people copy them from one screen to
# another. 8 characters of 31 give 31**8 ~ 8.5e11 codes; guesses are rate-limited per address.
RESUME_ALPHABET = "ABCDEFGHJKMNPQRSTUVWXYZ23456789"
RESUME_LENGTH = 8


def new_resume_code() -> str:
    """A fresh resume code, stored without the dash that `format_resume_code` shows."""
    return "".join(secrets.choice(RESUME_ALPHABET) for _ in range(RESUME_LENGTH))


def normalize_resume_code(typed: str) -> str | None:
    """What a participant typed ("abcd-efgh", " ABCD EFGH ") as stored, or None if it cannot be one."""
    code = "".join(ch for ch in typed.upper() if ch not in " -")
    if len(code) != RESUME_LENGTH or any(ch not in RESUME_ALPHABET for ch in code):
        return None
    return code


def format_resume_code(code: str) -> str:
    return f"{code[:4]}-{code[4:]}"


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
