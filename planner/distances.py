"""The three plan distances of Section 3.1, the composite distance and the explicability features.

Everything follows `shared/paper/READING.md` to the letter:

- A plan is traced in ITS OWN model (robot plans in M_R, expected plans in M_H); its steps are
  then named in the shared vocabulary of the action mapping (`ActionMapping.canonical_robot` /
  `canonical_human`), so that `waitatstopsign1 c` (M_R) and `waitatstopsign c` (M_H) are one
  action.
- Action distance: Jaccard distance of the sets of unique canonical ground actions.
- Causal-link distance: Jaccard distance of the sets of causal links `(producer, atom, consumer)`.
  Default extraction (Nguyen et al. 2012): for every positive precondition atom `p` of step `j`,
  the producer is the latest earlier step that added `p`, else the pseudo-step `init`; every
  positive goal atom is consumed by the pseudo-step `goal`. Negative preconditions (and equality,
  which grounding has already evaluated) make no link. Static precondition atoms DO make links
  (`init` produces them): READING.md names every positive precondition atom, and a model that
  adds a static precondition to an action is genuinely a different expectation.
  `LinkMode.ADJACENT` is the paper's literal variant `<a_i, p, a_{i+1}>` (an atom added by step
  i and required by step i+1), with no pseudo-steps; it is never the default.
- State-sequence distance: with n >= n' the two plans' lengths and s_k the state after step k,
  `(1/n) * (sum_{k=1..n'} d(s_k, s'_k) + n - n')`; s_0 is not compared; two empty plans are at 0.
  A state is its set of true FLUENT atoms, those some action of either model adds or deletes:
  pass `robot_task.fluent_mask | human_task.fluent_mask` (tasks from `ground_pair`, which share
  one atom numbering).
- Jaccard distance of two empty sets is 0 (the sets are equal); this is what makes identical
  plans distance 0 under every measure, including one-step plans under the adjacent variant.
- Composite distance `dA + dC + dS`; the distance-minimizing expected plan is the first plan of
  `E(P_H)` (in its deterministic order) whose composite is least; composites within 1e-12 of each
  other count as equal, so that float rounding of equal fractions (1/3 + 1/6 vs 1/2) never
  decides a tie.

Representation (shared with the reconciliation search, which builds on these helpers):
ground action names are interned to small ints by a `Vocabulary`; action sets are
`frozenset[int]` of those ids; a causal link is ONE int, `link_key(producer, atom, consumer)`
(ids and atom indices packed in 32-bit fields), link sets are `frozenset[int]`; states are the
Task's int bitsets and their Jaccard distance is two popcounts. Traces compare only when they were
made with the same `Vocabulary` and over tasks that share one atom numbering; `distances` checks
both.
"""

from __future__ import annotations

import enum
import threading
from collections.abc import Callable, Iterable, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field

from planner.errors import PlanFormatError, PlannerError
from planner.mapping import IDENTITY, ActionMapping
from planner.task import GroundAction, Task, iter_bits
from planner.validate import validate

__all__ = [
    "COMPOSITE_TIE_TOLERANCE", "DEFAULT_VOCABULARY", "GOAL", "INIT", "LINK_ATOM_SHIFT",
    "LINK_PRODUCER_SHIFT", "Distances", "Features", "LinkMode", "NoExpectedPlanError", "PlanTrace", "Vocabulary", "action_distance",
    "causal_link_distance", "causal_links", "distances", "features", "jaccard_distance",
    "link_key", "sequence_distance", "state_distance", "state_sequence_distance", "trace",
    "unpack_link",
]

#: Composites closer than this are a tie, broken by E(P_H) order (see the module docstring).
COMPOSITE_TIE_TOLERANCE = 1e-12

_FIELD_BITS = 32
_FIELD_MASK = (1 << _FIELD_BITS) - 1
#: Where `link_key` puts each field: the producer id above `LINK_PRODUCER_SHIFT`, the atom index
#: above `LINK_ATOM_SHIFT`, the consumer id in the low 32 bits. Hot loops that build keys inline
#: (the reconciliation search) read the layout from here.
LINK_PRODUCER_SHIFT = 2 * _FIELD_BITS
LINK_ATOM_SHIFT = _FIELD_BITS


class NoExpectedPlanError(PlannerError):
    """Features need at least one expected plan; M_H has none (unsolvable, or the cap is 0)."""


class LinkMode(enum.Enum):
    """How causal links are extracted; `NGUYEN` is READING.md's default."""

    NGUYEN = "nguyen"
    ADJACENT = "adjacent"


class Vocabulary:
    """Interns canonical ground-action names to ints so sets and links are cheap to compare.

    Ids 0 and 1 are the pseudo-steps `<init>` and `<goal>` (angle brackets: no PDDL name can
    collide with them). Ids are handed out in first-seen order and never reused; the table only
    grows, bounded by the distinct ground actions a process ever traces. Thread-safe.
    """

    def __init__(self) -> None:
        self._ids: dict[str, int] = {"<init>": 0, "<goal>": 1}
        self._names: list[str] = ["<init>", "<goal>"]
        self._lock = threading.Lock()

    def id(self, name: str) -> int:
        """The id of `name`, interning it on first sight."""
        i = self._ids.get(name)
        if i is not None:
            return i
        with self._lock:
            i = self._ids.get(name)
            if i is None:
                i = len(self._names)
                if i > _FIELD_MASK:
                    raise OverflowError("more than 2**32 distinct ground actions interned")
                self._names.append(name)
                self._ids[name] = i
            return i

    def name(self, i: int) -> str:
        return self._names[i]

    def __len__(self) -> int:
        return len(self._names)


#: The process-wide vocabulary `trace` uses unless given another one.
DEFAULT_VOCABULARY = Vocabulary()
INIT = 0
GOAL = 1


def link_key(producer: int, atom: int, consumer: int) -> int:
    """One causal link `(producer, atom, consumer)` packed into one int (32 bits a field)."""
    return (producer << LINK_PRODUCER_SHIFT) | (atom << LINK_ATOM_SHIFT) | consumer


def unpack_link(key: int) -> tuple[int, int, int]:
    """The inverse of `link_key`."""
    return key >> LINK_PRODUCER_SHIFT, (key >> LINK_ATOM_SHIFT) & _FIELD_MASK, key & _FIELD_MASK


def jaccard_distance(a: AbstractSet[int], b: AbstractSet[int]) -> float:
    """`1 - |a & b| / |a | b|`, and 0 for two empty sets."""
    if not a and not b:
        return 0.0
    inter = len(a & b)
    return 1.0 - inter / (len(a) + len(b) - inter)


def state_distance(a: int, b: int) -> float:
    """Jaccard distance of two states given as atom bitsets (mask them first); 0 if both empty."""
    union = (a | b).bit_count()
    if union == 0:
        return 0.0
    return 1.0 - (a & b).bit_count() / union


def sequence_distance(a: Sequence[int], b: Sequence[int], fluent_mask: int) -> float:
    """The state-sequence distance of two sequences of states s_1..s_n (s_0 excluded)."""
    n, n_short = (len(a), len(b)) if len(a) >= len(b) else (len(b), len(a))
    if n == 0:
        return 0.0
    total = float(n - n_short)
    for sa, sb in zip(a, b):
        total += state_distance(sa & fluent_mask, sb & fluent_mask)
    return total / n


def causal_links(actions: Sequence[GroundAction], ids: Sequence[int], goal_pos: int | None,
                 mode: LinkMode = LinkMode.NGUYEN) -> frozenset[int]:
    """The causal links of a step sequence, as `link_key` ints.

    `ids[j]` is the vocabulary id of step j's canonical name. `goal_pos` is the bitset of
    positive goal atoms consumed by the pseudo-step `goal` (None: a prefix, no goal links; the
    adjacent mode ignores it). The Nguyen extraction is one forward pass keeping, per atom, the
    latest step that added it: O(total preconditions + total add effects).
    """
    links: set[int] = set()
    if mode is LinkMode.ADJACENT:
        for j in range(1, len(actions)):
            producer, consumer = ids[j - 1], ids[j]
            for atom in iter_bits(actions[j - 1].add & actions[j].pre_pos):
                links.add(link_key(producer, atom, consumer))
        return frozenset(links)
    latest: dict[int, int] = {}
    for action, step in zip(actions, ids):
        for atom in iter_bits(action.pre_pos):
            links.add(link_key(latest.get(atom, INIT), atom, step))
        for atom in iter_bits(action.add):
            latest[atom] = step
    if goal_pos is not None:
        for atom in iter_bits(goal_pos):
            links.add(link_key(latest.get(atom, INIT), atom, GOAL))
    return frozenset(links)


@dataclass(frozen=True, slots=True)
class PlanTrace:
    """A plan run in its own model, in the shared vocabulary, ready to be compared.

    `steps` are canonical names, `ids` their vocabulary ids, `actions` the set of unique ids,
    `links` the causal-link keys, `states` the states s_1..s_n after each step (s_0 left out),
    masked to `fluent_mask` when one was given to `trace`. `atoms` is the task's atom table
    (identity-checked by `distances`), `goal_reached` whether s_n satisfies the goal.
    """

    steps: tuple[str, ...]
    ids: tuple[int, ...]
    actions: frozenset[int]
    links: frozenset[int]
    states: tuple[int, ...]
    cost: int
    goal_reached: bool
    mode: LinkMode
    atoms: tuple[str, ...] = field(repr=False, compare=False)
    vocabulary: Vocabulary = field(repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.steps)

    def link_names(self) -> list[tuple[str, str, str]]:
        """The links spelled out, sorted: for reports and tests, not the hot path."""
        out = []
        for key in self.links:
            p, atom, c = unpack_link(key)
            out.append((self.vocabulary.name(p), self.atoms[atom], self.vocabulary.name(c)))
        return sorted(out)


def trace(task: Task, steps: Sequence[str], canonical: Callable[[str], str] = IDENTITY.canonical_robot, *,
          fluent_mask: int | None = None, links: LinkMode = LinkMode.NGUYEN, goal_links: bool = True,
          vocabulary: Vocabulary = DEFAULT_VOCABULARY, source: str = "<plan>") -> PlanTrace:
    """Run `steps` in `task` and collect what the distances compare.

    The plan must be executable in `task` (a `PlanFormatError` naming `source` and the failing
    step otherwise); it need not reach the goal, so that prefixes can be traced too, but only
    goal-reaching plans should be compared as plans. `goal_links=False` leaves out the links
    into the pseudo-step `goal` (for prefixes).
    """
    run = validate(task, steps)
    if run.failed_step is not None:
        raise PlanFormatError(f"not executable in domain '{task.domain.name}': {run.message}", source,
                              0)
    actions = [task.actions[task.action_index[name]] for name in run.steps]
    names = tuple(canonical(name) for name in run.steps)
    ids = tuple(vocabulary.id(n) for n in names)
    states = run.states[1:]
    if fluent_mask is not None:
        states = tuple(s & fluent_mask for s in states)
    return PlanTrace(
        steps=names, ids=ids, actions=frozenset(ids),
        links=causal_links(actions, ids, task.goal_pos if goal_links else None, links),
        states=tuple(states), cost=run.cost, goal_reached=run.goal_reached, mode=links,
        atoms=task.atoms, vocabulary=vocabulary)


def _check_comparable(a: PlanTrace, b: PlanTrace) -> None:
    if a.vocabulary is not b.vocabulary:
        raise ValueError("traces made with different vocabularies cannot be compared")
    if a.atoms is not b.atoms and a.atoms != b.atoms:
        raise ValueError("traces over tasks with different atom numberings (use ground_pair)")
    if a.mode is not b.mode:
        raise ValueError(f"traces with different causal-link modes ({a.mode.value}, {b.mode.value})")


def action_distance(a: PlanTrace, b: PlanTrace) -> float:
    """dA: Jaccard distance of the sets of unique canonical ground actions."""
    return jaccard_distance(a.actions, b.actions)


def causal_link_distance(a: PlanTrace, b: PlanTrace) -> float:
    """dC: Jaccard distance of the causal-link sets."""
    return jaccard_distance(a.links, b.links)


def state_sequence_distance(a: PlanTrace, b: PlanTrace, fluent_mask: int) -> float:
    """dS over the traces' states, masked to `fluent_mask` (the union of both models' fluents)."""
    return sequence_distance(a.states, b.states, fluent_mask)


@dataclass(frozen=True, slots=True)
class Distances:
    """The feature vector (dA, dC, dS) of one plan pair."""

    action: float
    causal_link: float
    state_sequence: float

    @property
    def composite(self) -> float:
        """dA + dC + dS: the paper's L2 norm of this non-negative scalar is the scalar itself."""
        return self.action + self.causal_link + self.state_sequence

    def vector(self) -> tuple[float, float, float]:
        """In the column order the learned models use: (action, causal_link, state_sequence)."""
        return (self.action, self.causal_link, self.state_sequence)


def distances(robot: PlanTrace, human: PlanTrace, fluent_mask: int) -> Distances:
    """All three distances between two traces made comparable (see the module docstring)."""
    _check_comparable(robot, human)
    return Distances(action_distance(robot, human), causal_link_distance(robot, human),
                     state_sequence_distance(robot, human, fluent_mask))


@dataclass(frozen=True, slots=True)
class Features:
    """Distances to the distance-minimizing expected plan, which plan that was, and of how many."""

    distances: Distances
    expected_plan: tuple[str, ...]
    expected_index: int
    expected_count: int


def features(robot_task: Task, human_task: Task, robot_steps: Sequence[str],
             expected_plans: Iterable[Sequence[str]], mapping: ActionMapping = IDENTITY, *,
             links: LinkMode = LinkMode.NGUYEN, vocabulary: Vocabulary = DEFAULT_VOCABULARY,
             source: str = "<plan>") -> Features:
    """The explicability features of a robot plan against E(P_H) (`expected_plans`, in order).

    `robot_task` and `human_task` must come from one `ground_pair`. The robot plan runs in M_R,
    each expected plan in M_H; `expected_plan` in the result is in M_H's own names (the mapping
    only renames robot schemas). Raises `NoExpectedPlanError` when `expected_plans` is empty.
    """
    mask = robot_task.fluent_mask | human_task.fluent_mask
    robot = trace(robot_task, robot_steps, mapping.canonical_robot, fluent_mask=mask, links=links,
                  vocabulary=vocabulary, source=source)
    return best_expected(robot, human_task, expected_plans, mapping, mask, links=links,
                         vocabulary=vocabulary)


def best_expected(robot: PlanTrace, human_task: Task, expected_plans: Iterable[Sequence[str]],
                  mapping: ActionMapping, fluent_mask: int, *, links: LinkMode = LinkMode.NGUYEN,
                  vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> Features:
    """`features` for an already traced robot plan (saves re-tracing it per M_H variant)."""
    best: tuple[Distances, tuple[str, ...], int] | None = None
    count = 0
    for index, plan in enumerate(expected_plans):
        count += 1
        expected = trace(human_task, plan, mapping.canonical_human, fluent_mask=fluent_mask, links=links,
                         vocabulary=vocabulary, source=f"expected plan {index + 1}")
        d = distances(robot, expected, fluent_mask)
        if best is None or d.composite < best[0].composite - COMPOSITE_TIE_TOLERANCE:
            best = (d, tuple(plan), index)
    if best is None:
        raise NoExpectedPlanError(f"M_H '{human_task.domain.name}' has no expected plan for problem "
                                  f"'{human_task.problem.name}' (unsolvable?): features need one")
    return Features(best[0], best[1], best[2], count)
