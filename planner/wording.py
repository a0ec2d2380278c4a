"""A study's wording: how the participant pages say each fact in words (`wording.toml`).

Participants do not read PDDL, so a study may give each predicate a sentence template, `{0}`
the atom's first argument, `{1}` the second, and so on:

    [predicates]
    autonomous = "{0} is the autonomous car"
    at = "{0} is at {1} in lane {2}"

The order of the table is the order in which a plan's facts are listed (the ones a participant
needs first go first). A predicate without a template is worded generically ("car1 at lane2").
`parse_wording` checks every template when the study loads, so a typo reaches the researcher as
an error naming the file and the key instead of a participant as a broken sentence: the key must
be a predicate of robot.pddl or human.pddl, the template a non-empty string whose only fields
are `{0}`, `{1}`, ... below the predicate's number of arguments.
"""

from __future__ import annotations

import string
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from planner.errors import StudyError
from planner.package_files import no_unknown_keys
from planner.pddl.model import Domain

__all__ = ["WORDING_FILE", "parse_wording"]

WORDING_FILE = "wording.toml"


def parse_wording(data: Mapping[str, Any], path: Path, domains: tuple[Domain, ...]) -> Mapping[str, str]:
    """predicate -> template, in file order (wording.toml as parsed), checked against `domains`."""
    no_unknown_keys(data, {"predicates"}, str(path))
    table = data.get("predicates", {})
    if not isinstance(table, dict):
        raise StudyError(f"{path}: [predicates] must be a table of predicate = \"template\"")
    arity: dict[str, int] = {}
    for domain in domains:
        for p in domain.predicates:
            arity.setdefault(p.name, len(p.parameters))
    templates: dict[str, str] = {}
    for key, template in table.items():
        where = f"{path}: [predicates] {key}"
        if key not in arity:
            raise StudyError(f"{where}: no predicate '{key}' in robot.pddl or human.pddl")
        if not isinstance(template, str) or not template.strip():
            raise StudyError(f"{where}: the template must be a non-empty string")
        _check_fields(template, arity[key], where)
        templates[key] = template
    return MappingProxyType(templates)


def _check_fields(template: str, arguments: int, where: str) -> None:
    try:
        fields = [(name, spec, conversion) for _, name, spec, conversion in string.Formatter().parse(template)
                  if name is not None]
    except ValueError as exc:  # a lone { or }
        raise StudyError(f"{where}: {exc} (write {{{{ and }}}} for literal braces)") from None
    for name, spec, conversion in fields:
        if not name.isdigit() or spec or conversion:
            raise StudyError(f"{where}: '{{{name}{'!' + conversion if conversion else ''}"
                             f"{':' + spec if spec else ''}}}' is not an argument field; use {{0}}, {{1}}, ...")
        if int(name) >= arguments:
            raise StudyError(f"{where}: '{{{name}}}' but the predicate has {arguments} argument(s) "
                             f"({{0}} to {{{arguments - 1}}})" if arguments else
                             f"{where}: '{{{name}}}' but the predicate has no arguments")
