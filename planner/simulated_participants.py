"""Simulated participants for a pilot: each holds a hidden true human model M_H* and answers as a
person holding it would, one plan or question at a time.

`planner.synthetic.simulate_labels` makes a whole LABELS.csv at once; a pilot instead needs a
participant that is handed one plan by a live server and labels it, then answers the
questionnaire. Labels follow the rational-observer criterion (`planner.synthetic.judge_optimal`:
the action is applicable in M_H* and starts a cost-optimal M_H* continuation), so they do not
depend on the features the platform computes. Answers follow `planner.truth.implied_answers`;
where M_H* does not decide a question the participant picks an option at random. Every judgement
and every answer flips with probability `noise` (an answer flips to another option, uniformly).

Participants holding the same model share its grounded tasks and cost-to-go caches (`TrueModel`),
so a pilot of many participants plans each state once.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass, field

from planner.grounding import ground_pair
from planner.mapping import ActionMapping
from planner.pddl.model import Domain, Problem
from planner.synthetic import CostToGo, judge_optimal
from planner.task import Task
from planner.truth import implied_answers

__all__ = ["SimulatedParticipant", "TrueModel", "population"]


@dataclass
class TrueModel:
    """One hidden M_H*, with what judging plans against it needs, computed once per problem."""

    name: str
    domain: Domain
    robot: Domain
    mapping: ActionMapping
    answers: dict[str, str | None]
    _tasks: dict[str, tuple[Task, Task, CostToGo]] = field(default_factory=dict, repr=False)

    @classmethod
    def of(cls, name: str, domain: Domain, *, robot: Domain, base: Domain, mapping: ActionMapping,
           questions: Sequence[object]) -> TrueModel:
        return cls(name, domain, robot, mapping.for_human(domain),
                   implied_answers(base, domain, questions))  # type: ignore[arg-type]

    def judge(self, problem: Problem, steps: Sequence[str]) -> list[int]:
        """The noise-free label of each step (1 explicable, 0 not)."""
        if problem.name not in self._tasks:
            robot_task, human_task = ground_pair(self.robot, self.domain, problem)
            self._tasks[problem.name] = (robot_task, human_task, CostToGo(human_task))
        robot_task, human_task, cost_to_go = self._tasks[problem.name]
        return judge_optimal(robot_task, human_task, steps, self.mapping, cost_to_go)


@dataclass
class SimulatedParticipant:
    """One participant: a true model, a noise level and two own seeded random streams: `rng` for
    the labels (and the pauses between them), `answer_rng` for the questionnaire. The server
    deals each participant plans of its own choosing, so how many labels a participant draws
    varies from run to run; with its own stream, what the participant answers does not vary
    with it, and a pilot's human model is the same for the same seed."""

    number: int
    model: TrueModel
    noise: float
    rng: random.Random
    answer_rng: random.Random

    def labels(self, problem: Problem, steps: Sequence[str]) -> list[int]:
        return [1 - v if self.rng.random() < self.noise else v for v in self.model.judge(problem, steps)]

    def answer(self, question_id: str, options: Sequence[str]) -> str:
        """The option this participant picks among `options` (values, in the page's order)."""
        implied = self.model.answers.get(question_id)
        if implied is None or implied not in options:
            return self.answer_rng.choice(list(options))
        if len(options) > 1 and self.answer_rng.random() < self.noise:
            return self.answer_rng.choice([o for o in options if o != implied])
        return implied


def population(models: Sequence[tuple[TrueModel, float]], count: int, *, noise: float,
               seed: int) -> list[SimulatedParticipant]:
    """`count` participants; `models` pairs each true model with its share of the participants
    (the first model takes what the others' rounded shares leave). Who holds which model is
    shuffled with `seed`, and each participant's own stream derives from `seed` and its number,
    so one participant's choices never shift another's."""
    if count < 0:
        raise ValueError(f"the number of participants must not be negative, got {count}")
    if not 0.0 <= noise <= 1.0:
        raise ValueError(f"noise is a probability, got {noise}")
    if not models:
        raise ValueError("a population needs at least one true model")
    shares = [share for _, share in models[1:]]
    if any(not 0.0 <= s <= 1.0 for s in shares) or sum(shares) > 1.0:
        raise ValueError(f"the shares of the other models must lie in [0, 1] and sum to at most 1, got {shares}")
    holders: list[TrueModel] = []
    for model, share in models[1:]:
        holders += [model] * round(share * count)
    holders = [models[0][0]] * max(0, count - len(holders)) + holders[:count]
    random.Random(seed).shuffle(holders)
    return [SimulatedParticipant(n, model, noise, rng=random.Random(f"{seed}:{n}"),
                                 answer_rng=random.Random(f"{seed}:{n}:answers"))
            for n, model in enumerate(holders, start=1)]
