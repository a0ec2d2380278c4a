"""`explicable serve` (app/cli/serve.py), and the CLI's promise to stay free of the web stack."""

from __future__ import annotations

import subprocess
import sys

from cli_support import REPO, run


def test_serve_refuses_an_unmigrated_database(env: dict[str, str]) -> None:
    code, _, err = run(env, "serve", "--port", "1")
    assert code == 2 and "explicable db upgrade" in err


def test_cli_import_does_not_load_the_web_stack() -> None:
    probe = ("import sys, app.cli; heavy = [m for m in ('fastapi', 'sqlalchemy', 'alembic', 'uvicorn') "
             "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == "[]"
