"""`explicable user create|list|disable`: the console's accounts (researchers and admins).

Passwords are read from a hidden prompt (asked twice), or with `--password-stdin` from the first
line of standard input, for scripts; never from the command line, where `ps` and shell history
would show them. The reads and writes are `app.services.accounts`.
"""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from app.cli import cli
from app.cli.database import database_session
from app.cli.errors import fail, print_json
from app.cli.options import JsonOption

user_app = typer.Typer(
    name="user",
    help="Console accounts: create researchers and admins, list and disable them.",
    no_args_is_help=True,
)
cli.add_typer(user_app, name="user")


def _password(from_stdin: bool) -> str:
    if from_stdin:
        line = sys.stdin.readline()
        if not line:
            fail("--password-stdin: standard input is empty")
        return line.rstrip("\r\n")
    return typer.prompt("Password", hide_input=True, confirmation_prompt=True)


@user_app.command("create")
def create(
    email: Annotated[str, typer.Argument(help="The account's email address (its login name).")],
    role: Annotated[str, typer.Option("--role", help="admin (reads and changes studies) or researcher "
                                                     "(reads and exports).")],
    password_stdin: Annotated[bool, typer.Option(
        "--password-stdin", help="Read the password from the first line of standard input.")] = False,
    json_output: JsonOption = False,
) -> None:
    """Create a console account (the password: at least 12 characters)."""
    from app.db import run_write
    from app.errors import AppError
    from app.models import utcnow
    from app.services.accounts import ROLES, check_password, create_user

    if role not in ROLES:
        fail(f"--role must be admin or researcher, not {role!r}")
    password = _password(password_stdin)
    try:
        check_password(password)
    except AppError as error:
        fail(error.message)
    with database_session() as session:
        try:
            user = run_write(session, lambda s: create_user(s, email=email, password=password, role=role,
                                                            now=utcnow()))
        except AppError as error:
            fail(error.message)
    if json_output:
        print_json({"email": user.email, "role": user.role, "active": user.is_active})
    else:
        typer.echo(f"{user.email}: {user.role} account created; log in at /admin/login")


@user_app.command("list")
def list_accounts(json_output: JsonOption = False) -> None:
    """Every account: email, role, active or disabled, last login."""
    from app.services.accounts import list_users

    with database_session() as session:
        users = list_users(session)
    if json_output:
        print_json([{"email": u.email, "role": u.role, "active": u.is_active,
                     "created_at": u.created_at.isoformat(),
                     "last_login_at": u.last_login_at.isoformat() if u.last_login_at else None} for u in users])
        return
    if not users:
        typer.echo("no accounts yet: create the first admin with "
                   "`explicable user create EMAIL --role admin`")
        return
    width = max(len(u.email) for u in users)
    for u in users:
        last = u.last_login_at.strftime("%Y-%m-%d %H:%M UTC") if u.last_login_at else "never"
        typer.echo(f"{u.email:<{width}}  {u.role:<10}  {'active' if u.is_active else 'disabled':<8}  "
                   f"last login {last}")


@user_app.command("disable")
def disable(
    email: Annotated[str, typer.Argument(help="The account to disable.")],
    json_output: JsonOption = False,
) -> None:
    """Disable an account and end its sessions (accounts are kept: approvals name them)."""
    from app.db import run_write
    from app.errors import AppError
    from app.models import utcnow
    from app.services.accounts import disable_user

    with database_session() as session:
        try:
            user = run_write(session, lambda s: disable_user(s, email=email, now=utcnow()))
        except AppError as error:
            fail(error.message)
    if json_output:
        print_json({"email": user.email, "role": user.role, "active": user.is_active})
    else:
        typer.echo(f"{user.email}: disabled; its sessions are ended")
