"""Plans in the IPC format: reading Fast Downward's files, writing them back, refusing junk."""

from __future__ import annotations

import pytest

from planner.errors import PlanFormatError
from planner.plans import format_plan, normalize_step, parse_plan, read_plan

FD_PLAN = """(pick ball1 rooma left)
(MOVE  rooma   roomb)
; a comment line
(drop ball1 roomb left) ; trailing comment
; cost = 3 (unit cost)
"""


def test_fast_downward_plan_files_read_as_canonical_steps() -> None:
    assert parse_plan(FD_PLAN) == ["pick ball1 rooma left", "move rooma roomb", "drop ball1 roomb left"]


def test_format_then_parse_is_the_identity_and_writes_the_cost_comment() -> None:
    steps = ["pick ball1 rooma left", "move rooma roomb"]
    text = format_plan(steps, 2, unit_cost=True)
    assert text == "(pick ball1 rooma left)\n(move rooma roomb)\n; cost = 2 (unit cost)\n"
    assert parse_plan(text) == steps
    assert format_plan([], 0) == "; cost = 0 (general cost)\n"
    assert parse_plan(format_plan([], 0)) == []


@pytest.mark.parametrize(("text", "line", "fragment"), [
    ("(a b)\nmove a b\n", 2, "expected one action"),
    ("(a b)\n\n(a (b))\n", 3, "expected one action"),
    ("()\n", 1, "empty action"),
    ("(a b\n", 1, "expected one action"),
])
def test_malformed_lines_are_refused_naming_the_line(text: str, line: int, fragment: str) -> None:
    with pytest.raises(PlanFormatError, match=fragment) as err:
        parse_plan(text, "plan.txt")
    assert err.value.line == line
    assert str(err.value).startswith(f"plan.txt:{line}: ")


def test_normalize_step_accepts_both_spellings() -> None:
    assert normalize_step("(Move A  B)") == normalize_step(" move a b ") == "move a b"


def test_read_plan_errors_name_the_file(tmp_path) -> None:
    with pytest.raises(PlanFormatError, match="cannot read plan file"):
        read_plan(tmp_path / "missing.plan")
    bad = tmp_path / "bin.plan"
    bad.write_bytes(b"\xff\xfe(")
    with pytest.raises(PlanFormatError, match="not UTF-8"):
        read_plan(bad)
