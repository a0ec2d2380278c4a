"""Routes only route (issue 10): no module under app/routes imports the database layer; the
queries live in app/services, which hand routes typed views. (house's purity test in
tests/planner/test_purity.py asserts the same once it lands; this one guards it meanwhile.)"""

from __future__ import annotations

import ast
from pathlib import Path

ROUTES = Path(__file__).resolve().parents[2] / "app" / "routes"
FORBIDDEN = ("app.models", "app.db", "sqlalchemy")


def imported_modules(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def test_no_route_module_imports_the_database_layer() -> None:
    offenders = {
        str(path.relative_to(ROUTES.parent.parent)): sorted(
            name for name in imported_modules(path) if any(name == f or name.startswith(f + ".") for f in FORBIDDEN))
        for path in sorted(ROUTES.rglob("*.py"))
    }
    assert {path: names for path, names in offenders.items() if names} == {}
