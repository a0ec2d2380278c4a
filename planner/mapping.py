"""The action mapping between M_H and M_R names, and the canonical names distances compare.

A mapping file (TOML) has an `[actions]` table: `human_schema = "robot_schema"`, or a list of
robot schemas for a many-to-one correspondence (`waitatstopsign = ["waitatstopsign1", ...]`).
Distances compare ground actions after mapping, both plans spoken in one vocabulary: a robot
schema listed under a human schema takes the human name; every other schema keeps its own name.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from planner.errors import MappingError
from planner.pddl.model import Domain


@dataclass(frozen=True)
class ActionMapping:
    """`robot_to_human[robot_schema] = human_schema` for the schemas whose names differ."""

    robot_to_human: dict[str, str] = field(default_factory=dict)

    def canonical_robot(self, step: str) -> str:
        """A robot ground action "schema a b" in the shared vocabulary."""
        schema, _, rest = step.partition(" ")
        human = self.robot_to_human.get(schema)
        if human is None:
            return step
        return f"{human} {rest}" if rest else human

    def canonical_human(self, step: str) -> str:
        """A human ground action in the shared vocabulary: human names are the vocabulary."""
        return step

    def for_human(self, human: Domain) -> ActionMapping:
        """The mapping restricted to entries whose human schema exists in `human`.

        A study's mapping serves every version of M_H its questionnaire can produce: an entry such
        as waitatstopsign <- waitatstopsign1..3 only applies once an answer has added
        waitatstopsign; before that M_H has the robot's own schemas and robot names stay as they are.
        """
        return ActionMapping({r: h for r, h in self.robot_to_human.items() if human.action(h) is not None})

    def unused_entries(self, human: Domain) -> list[str]:
        """Human schemas the mapping names that `human` lacks (entries `for_human` drops)."""
        return sorted({h for h in self.robot_to_human.values() if human.action(h) is None})

    def check(self, robot: Domain, human: Domain, source: str = "mapping") -> None:
        """Every robot schema named must exist in M_R, with as many parameters as its M_H schema.

        Entries whose human schema `human` lacks are not errors (see `for_human`); callers tell
        the user about them with `unused_entries`.
        """
        for r, h in self.robot_to_human.items():
            ra, ha = robot.action(r), human.action(h)
            if ra is None:
                raise MappingError(f"{source}: robot action '{r}' (mapped from '{h}') is not in the robot "
                                   f"model '{robot.name}'")
            if ha is not None and len(ra.parameters) != len(ha.parameters):
                raise MappingError(f"{source}: '{h}' takes {len(ha.parameters)} parameter(s) but robot "
                                   f"action '{r}' takes {len(ra.parameters)}")


IDENTITY = ActionMapping()


def parse_mapping(text: str, source: str = "<mapping>") -> ActionMapping:
    """Read the TOML text of a mapping file; errors name the file."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MappingError(f"{source}: {exc}") from None
    unknown = set(data) - {"actions"}
    if unknown:
        raise MappingError(f"{source}: unknown table(s) {sorted(unknown)}; expected only [actions]")
    table = data.get("actions", {})
    if not isinstance(table, dict):
        raise MappingError(f"{source}: [actions] must be a table of human_schema = \"robot_schema\"")
    robot_to_human: dict[str, str] = {}
    for human, robots in table.items():
        names = [robots] if isinstance(robots, str) else robots
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise MappingError(f"{source}: '{human}' must map to a robot schema name or a list of them")
        for r in names:
            r = r.lower()
            if r in robot_to_human:
                raise MappingError(f"{source}: robot action '{r}' is mapped twice "
                                   f"('{robot_to_human[r]}' and '{human.lower()}')")
            if r != human.lower():
                robot_to_human[r] = human.lower()
    return ActionMapping(robot_to_human)


def load_mapping(path: str | Path) -> ActionMapping:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise MappingError(f"{path}: cannot read mapping file ({exc.strerror})") from None
    return parse_mapping(text, str(path))


def resolve_mapping(path: str | Path | None, robot: Domain, human: Domain) -> tuple[ActionMapping, list[str]]:
    """Load (or default to the identity), check against both models and restrict to M_H.

    Returns the mapping that applies to this M_H and the human schemas it named that M_H lacks,
    for the caller to report (a study's mapping covers every M_H version its answers produce).
    """
    if path is None:
        return IDENTITY, []
    mapping = load_mapping(path)
    mapping.check(robot, human, str(path))
    return mapping.for_human(human), mapping.unused_entries(human)
