"""Atoms and actions in words, for participants who do not read PDDL.

The words are study data: each study package may bring a phrasebook (`wording.toml`, predicate
-> sentence template, `{0}` the first argument; checked by `planner.wording` when the study
loads), stored with the study version. Any predicate without a template is worded generically
("car1 at lane2", "light on: car1").
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping

from app.models import StudyVersion

#: predicate -> sentence template, in the order facts are listed.
Phrasebook = Mapping[str, str]


def phrasebook_of(version: StudyVersion) -> dict[str, str]:
    """The study version's phrasebook, as imported from its wording.toml (empty without one)."""
    return {predicate: template for predicate, template in (version.wording or [])}


def _split(atom: str) -> tuple[bool, str, list[str]]:
    text = atom.strip()
    negated = text.startswith("(not ")
    if negated:
        text = text[len("(not "):-1].strip()
    parts = text.strip("()").split()
    return negated, (parts[0] if parts else ""), parts[1:]


def humanize(name: str) -> str:
    """`waitatstopsign1` stays as is; `on-tray` -> `on tray`; `at_stop` -> `at stop`."""
    return re.sub(r"[-_]+", " ", name).strip()


def describe_atom(atom: str, phrasebook: Phrasebook) -> str:
    """One atom (or negated atom) as a sentence: the phrasebook's template, else generic words."""
    negated, predicate, args = _split(atom)
    template = phrasebook.get(predicate)
    if template is not None:
        try:
            sentence = template.format(*args)
        except IndexError:
            sentence = None
        if sentence is not None:
            return f"not: {sentence}" if negated else sentence
    words = humanize(predicate)
    if not args:
        sentence = words
    elif len(args) == 1:
        sentence = f"{args[0]} {words}"
    else:
        sentence = f"{args[0]} {words} {' '.join(args[1:])}"
    return f"not ({sentence})" if negated else sentence


def describe_action(action: str) -> str:
    """A ground action as shown beside its label buttons: schema name first, then arguments."""
    name, *args = action.split()
    return f"{humanize(name)}({', '.join(args)})" if args else humanize(name)


def phrase_order(phrasebook: Phrasebook) -> Callable[[str], tuple[int, str]]:
    """Sort key listing atoms in the phrasebook's order (the facts a participant needs first)."""
    position = {predicate: i for i, predicate in enumerate(phrasebook)}

    def key(atom: str) -> tuple[int, str]:
        _, predicate, _ = _split(atom)
        return (position.get(predicate, len(position)), atom)

    return key
