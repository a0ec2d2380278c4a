"""Tokenise PDDL into nested lists that remember where each token came from.

Positions are the reason the project parses PDDL itself: the well-kept parsers either give no
line and column for semantic faults (tarski, unified-planning) or reject valid IPC files
(upper-case keywords, function-valued costs in the `pddl` package). See planner/pddl/parser.py.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from planner.errors import PDDLParseError


@dataclass(frozen=True, slots=True)
class Symbol:
    """One token, lower-cased (PDDL is case-insensitive), with its 1-based position."""

    text: str
    line: int
    column: int


@dataclass(frozen=True, slots=True)
class SList:
    """A parenthesised list; `line`/`column` locate its opening parenthesis."""

    items: tuple["SExpr", ...]
    line: int
    column: int
    end_line: int = field(default=0, compare=False)
    end_column: int = field(default=0, compare=False)

    def head(self) -> str | None:
        """The first token's text when it is a symbol, else None."""
        if self.items and isinstance(self.items[0], Symbol):
            return self.items[0].text
        return None


SExpr = Symbol | SList


SECTION_KEYWORDS = frozenset({
    ":requirements", ":types", ":constants", ":predicates", ":functions", ":action", ":derived",
    ":durative-action", ":domain", ":objects", ":init", ":goal", ":metric", ":constraints",
})


# A token: a parenthesis, a comment (skipped), or a word. A word ends at white space, a
# parenthesis, ';' or a '?' that does not start it, as in Fast Downward's reader: `(aircraft?a)`
# is `(aircraft ?a)`. White space is exactly PDDL's (not every Unicode space).
_TOKEN = re.compile(r"[()]|;[^\n]*|[^ \t\r\n\f\v();][^ \t\r\n\f\v();?]*")


def parse_sexprs(text: str, filename: str) -> list[SExpr]:
    """Read every top-level expression of `text`; comments (`;` to end of line) are skipped.

    A missing ')' is reported where it shows: at the first section (`(:action`, `(:init`, ...)
    that opens inside another one, else at the outermost '(' left open.
    """
    stack: list[tuple[list[SExpr], int, int]] = []
    misplaced: tuple[str, int, int, int, int] | None = None
    top: list[SExpr] = []
    current = top
    line, line_start, last = 1, 0, 0
    for match in _TOKEN.finditer(text):
        start = match.start()
        newlines = text.count("\n", last, start)
        if newlines:
            line += newlines
            line_start = text.rfind("\n", last, start) + 1
        last = start
        col = start - line_start + 1
        word = match.group()
        if word == "(":
            stack.append((current, line, col))
            current = []
        elif word == ")":
            if not stack:
                raise PDDLParseError("unexpected ')' with no matching '('", filename, line, col)
            parent, oline, ocol = stack.pop()
            parent.append(SList(tuple(current), oline, ocol, line, col))
            current = parent
        elif word[0] != ";":
            word = word.lower()
            if misplaced is None and not current and len(stack) >= 3 and word in SECTION_KEYWORDS:
                _, pline, pcol = stack[-1]
                _, oline, ocol = stack[-2]
                misplaced = (word, pline, pcol, oline, ocol)
            current.append(Symbol(word, line, col))
    line += text.count("\n", last)
    if stack and misplaced is not None:
        word, pline, pcol, oline, ocol = misplaced
        raise PDDLParseError(
            f"missing ')': section '{word}' starts inside the list opened at line {oline}, "
            f"column {ocol}, which is not closed before it", filename, pline, pcol,
        )
    if stack:
        _, oline, ocol = stack[-1]
        raise PDDLParseError(
            f"missing ')': the '(' opened here is never closed (end of file at line {line})",
            filename, oline, ocol,
        )
    return top
