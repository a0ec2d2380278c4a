"""`planner` is the method and nothing else: importing it (every module) pulls in no web or
database code. Checked in a fresh interpreter, since this test process has imported anything."""

from __future__ import annotations

import json
import pkgutil
import subprocess
import sys
from pathlib import Path

FORBIDDEN = ("app", "fastapi", "sqlalchemy", "starlette", "jinja2", "uvicorn", "alembic", "pydantic")
REPO = Path(__file__).resolve().parents[2]


def test_importing_every_planner_module_imports_no_web_or_database_package() -> None:
    modules = sorted(m.name for m in pkgutil.walk_packages([str(REPO / "planner")], "planner."))
    assert "planner.search" in modules and "planner.fast_downward" in modules
    script = (
        "import importlib, json, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        f"print(json.dumps(sorted({{n.split('.')[0] for n in sys.modules}} & set({list(FORBIDDEN)!r}))))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], check=False, capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == []


def test_the_planning_cli_does_not_import_the_web_stack() -> None:
    script = ("import sys\nfrom app.cli import planning\n"
              "print(sorted(n for n in ('fastapi', 'sqlalchemy', 'starlette', 'jinja2') if n in sys.modules))")
    out = subprocess.run([sys.executable, "-c", script], check=False, capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
