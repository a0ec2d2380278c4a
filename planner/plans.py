"""Plans in the IPC format Fast Downward reads and writes.

One action a line as `(name arg ...)`; `;` starts a comment (Fast Downward's last line is
`; cost = N (unit cost)` or `(general cost)`). Steps are handled as canonical lower-case
"name arg ..." strings everywhere in the project.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from planner.errors import PlanFormatError


def normalize_step(text: str) -> str:
    """"(Move A  B)" or "move a b" -> "move a b"."""
    t = text.strip()
    if t.startswith("(") and t.endswith(")"):
        t = t[1:-1]
    return " ".join(t.lower().split())


def parse_plan(text: str, filename: str = "<plan>") -> list[str]:
    """Read a plan; a line that is not `(action ...)` or a comment is an error naming the line."""
    steps: list[str] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        if not (line.startswith("(") and line.endswith(")")) or line.count("(") != 1 or line.count(")") != 1:
            raise PlanFormatError(f"expected one action such as '(move a b)' per line, found '{line}'",
                                  filename, lineno)
        step = normalize_step(line)
        if not step:
            raise PlanFormatError("empty action '()'", filename, lineno)
        steps.append(step)
    return steps


def read_plan(path: str | Path) -> list[str]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise PlanFormatError(f"cannot read plan file ({exc.strerror})", str(path)) from None
    except UnicodeDecodeError:
        raise PlanFormatError("plan file is not UTF-8 text", str(path)) from None
    return parse_plan(text, str(path))


def format_plan(steps: Iterable[str], cost: int | None = None, unit_cost: bool = False) -> str:
    """The IPC text of a plan, with Fast Downward's cost comment when `cost` is given."""
    lines = [f"({s})" for s in steps]
    if cost is not None:
        lines.append(f"; cost = {cost} ({'unit' if unit_cost else 'general'} cost)")
    return "\n".join(lines) + "\n"
