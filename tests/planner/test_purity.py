"""`planner` is the method and nothing else: importing it (every module) pulls in no web or
database code (checked in a fresh interpreter, since this test process has imported anything).
And the shape the code keeps: no import cycle among `planner/` modules, type hints that resolve,
and routes that only route (no module under `app/routes/` imports the database layer)."""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import pkgutil
import subprocess
import sys
import typing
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


# --- the shape of the code: no import cycles in planner/, routes that only route ---------------

def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported_modules(path: Path, known: set[str]) -> set[str]:
    """Every module of `known` that `path` imports anywhere: at the top, inside functions (run
    time, later) and under `if TYPE_CHECKING:` (for types); `from pkg import name` counts as an
    import of `pkg.name` when that is a module, else of `pkg`."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f"{path}:{node.lineno}: relative import"
            for alias in node.names:
                submodule = f"{node.module}.{alias.name}"
                found.add(submodule if submodule in known else node.module)
    return found & known


def _planner_import_graph() -> dict[str, set[str]]:
    files = {_module_name(p): p for p in (REPO / "planner").rglob("*.py")}
    known = set(files)
    return {name: _imported_modules(path, known) - {name} for name, path in sorted(files.items())}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of `graph` as a path [a, b, ..., a], or None (depth-first, colouring)."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for start in graph:
        if start not in state and (found := visit(start)):
            return found
    return None


def test_the_cycle_finder_finds_cycles() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_no_import_cycle_among_planner_modules_at_run_time_or_for_types() -> None:
    graph = _planner_import_graph()
    assert "planner.questionnaire" in graph["planner.aggregate"]  # the graph sees real imports
    cycle = _cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_type_hints_of_every_public_planner_function_resolve() -> None:
    """`typing.get_type_hints` works on every public function, class and method of `planner`
    (an annotation naming a type imported only under TYPE_CHECKING would fail here)."""
    failures = []
    for name in sorted(m.name for m in pkgutil.walk_packages([str(REPO / "planner")], "planner.")):
        module = importlib.import_module(name)
        for attr, obj in vars(module).items():
            if attr.startswith("_") or getattr(obj, "__module__", None) != name:
                continue
            targets = [obj]
            if inspect.isclass(obj):
                targets += [f for m, f in vars(obj).items() if not m.startswith("_") and inspect.isfunction(f)]
            elif not inspect.isfunction(obj):
                continue
            for target in targets:
                try:
                    typing.get_type_hints(target)
                except Exception as exc:  # NameError mostly; any failure is a finding
                    failures.append(f"{name}.{getattr(target, '__qualname__', attr)}: {exc!r}")
    assert failures == []


DATABASE_LAYER = ("app.models", "app.db", "sqlalchemy")


def test_no_route_module_imports_the_database_layer() -> None:
    offenders = []
    for path in sorted((REPO / "app" / "routes").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{path.relative_to(REPO)}:{node.lineno}: {n}" for n in names
                          if any(n == layer or n.startswith(layer + ".") for layer in DATABASE_LAYER)]
    assert offenders == []
