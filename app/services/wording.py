"""Atoms and actions in words, for participants who do not read PDDL.

Each study renderer may bring a phrasebook (predicate -> sentence template, `{0}` the first
argument); any predicate without one is worded generically ("car1 at lane2", "light on: car1").
"""

from __future__ import annotations

import re

PHRASEBOOKS: dict[str, dict[str, str]] = {"generic": {}}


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


def describe_atom(atom: str, renderer: str = "generic") -> str:
    negated, predicate, args = _split(atom)
    template = PHRASEBOOKS.get(renderer, {}).get(predicate)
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
