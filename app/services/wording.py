"""Atoms and actions in words, for participants who do not read PDDL.

Each study renderer may bring a phrasebook (predicate -> sentence template, `{0}` the first
argument); any predicate without one is worded generically ("car1 at lane2", "light on: car1").
"""

from __future__ import annotations

import re

CAR = {
    "autonomous": "{0} is the autonomous car",
    "policecar": "{0} is a police car",
    "at": "{0} is at {1} in lane {2}",
    "next": "{1} comes after {0}",
    "leftof": "lane {0} is left of lane {1}",
    "occupied": "{0} in lane {1} is blocked",
    "hazard": "hazard at {0} in lane {1}",
    "pedestrian": "a pedestrian at {0}, lane {1}",
    "besideemergency": "{0} in lane {1} is beside an emergency vehicle",
    "speedlimit": "low speed limit at {0} in lane {1}",
    "parkingspot": "free parking space at {0} in lane {1}",
    "stopallowed": "stopping is allowed at {0} in lane {1}",
    "leftlighton": "{0}'s left turn signal is on",
    "rightlighton": "{0}'s right turn signal is on",
    "squeezingleft": "{0} is a third of the way into the lane on its left",
    "squeezingleft2": "{0} is two thirds of the way into the lane on its left",
    "squeezingright": "{0} is a third of the way into the lane on its right",
    "squeezingright2": "{0} is two thirds of the way into the lane on its right",
    "slow": "{0} is driving slowly",
    "stopped": "{0} is stopped",
    "stopsign": "stop sign at {0} in lane {1}",
    "straight": "straight on from {0} ({1}) leads to {2} ({3})",
    "leftturn": "turning left from {0} ({1}) leads to {2} ({3})",
    "rightturn": "turning right from {0} ({1}) leads to {2} ({3})",
    "waiting1": "{0} has waited at the stop sign once",
    "waiting2": "{0} has waited at the stop sign twice",
    "waiting3": "{0} has waited at the stop sign three times",
    "clock": "the time is {0}",
    "nexttick": "{1} comes after {0}",
    "clearedfor": "from {1} on, every car with priority over {0} has crossed",
    "crossesat": "{0} crosses at {1}",
}

DELIVERY = {
    "robotat": "the robot is in the {0}",
    "holding": "the robot holds {0}",
    "onplace": "{0} stands on the {1}",
    "on": "{0} is on top of {1}",
    "path": "the robot can drive from the {0} to the {1}",
    "placeat": "{0} is in the {1}",
    "tray": "{0} is the robot's tray",
    "emptyplace": "nothing is on the {0}",
    "inplace": "{0} is in the stack on the {1}",
    "clear": "nothing is on top of {0}",
    "handempty": "the robot's gripper is empty",
}

PHRASEBOOKS: dict[str, dict[str, str]] = {"generic": {}, "car": CAR, "delivery": DELIVERY}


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


def phrase_order(renderer: str):  # type: ignore[no-untyped-def]
    """Sort key listing atoms in the phrasebook's order (the facts a participant needs first)."""
    book = list(PHRASEBOOKS.get(renderer, {}))

    def key(atom: str) -> tuple[int, str]:
        _, predicate, _ = _split(atom)
        return (book.index(predicate) if predicate in book else len(book), atom)

    return key
