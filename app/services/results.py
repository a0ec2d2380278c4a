"""The test phase's results: per problem the explicable and the optimal plan's scores, the
Wilcoxon test across problems (`planner.results`), the figures, and the files of an export.

Scores come from the submitted test-phase labels of the published plans, as the learning
pipeline computes them (`planner.features.plan_scores`: the share of a plan's steps a
participant labelled explicable). Where the pick is the optimal plan, both rows rest on the same
labels. `write_results` writes `results.json`, the figures and `test_labels.csv`, from which
every number can be recomputed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from app.services.figures import costs_figure, curve_figure, scores_figure
from app.services.phase_labels import phase_labels
from app.services.publish import latest_publication
from app.services.study_package import load_stored
from planner.features import LabelRow, plan_scores, write_labels
from planner.results import PlanOutcome, ProblemOutcome, Results, compare


FIGURES = ("test_scores.svg", "test_costs.svg", "search_curve.svg")


@dataclass(frozen=True)
class ResultsReport:
    slug: str
    publication: int
    job_id: int
    model_version: int
    human_version: int | None
    results: Results
    labels: tuple[LabelRow, ...]
    figures: dict[str, str]             # file name -> SVG text

    def as_json(self) -> dict[str, Any]:
        return {"study": self.slug, "publication": self.publication, "generation_job": self.job_id,
                "model_version": self.model_version, "human_version": self.human_version,
                "labels": len(self.labels), **self.results.as_json()}


def study_results(session: Session, *, slug: str, with_figures: bool = True) -> ResultsReport:
    """The results of the latest publication, with every figure or (`with_figures` False) none."""
    outcomes, publication, labels = _outcomes(session, slug)
    results = compare(outcomes)
    figures = {name: _figure(session, name, outcomes, publication.job_id) for name in FIGURES} if with_figures else {}
    return ResultsReport(slug, publication.id, publication.job_id, publication.model_version,
                         publication.human_version, results, tuple(labels), figures)


def results_figure(session: Session, *, slug: str, name: str) -> str:
    """One figure of the results (a page's image): drawn from the per-problem outcomes only, since
    the Wilcoxon test across problems (seconds: scipy's exact permutation test) is not in it."""
    outcomes, publication, _ = _outcomes(session, slug)
    return _figure(session, name, outcomes, publication.job_id)


def _figure(session: Session, name: str, outcomes: list[ProblemOutcome], job_id: int) -> str:
    from app.services.generation import problem_results

    rows = [o.as_json() for o in outcomes]
    if name == "test_scores.svg":
        return scores_figure(rows)
    if name == "test_costs.svg":
        return costs_figure(rows)
    curves = {k: [list(p) for p in g.curve] for k, g in problem_results(session, job_id=job_id).items()}
    return curve_figure(curves)


def _outcomes(session: Session, slug: str) -> tuple[list[ProblemOutcome], Any, list[LabelRow]]:
    """Per test problem, the published explicable and optimal plans with their scores; the
    publication; the test-phase labels they come from."""
    stored = load_stored(session, slug)
    publication = latest_publication(session, study_id=stored.study_id, version_id=stored.version_id)
    keys = {key for roles in publication.plans.values() for key in roles.values()}
    labels = phase_labels(session, version_id=stored.version_id, phase="test", plan_keys=keys)
    test_plans = [p for p in stored.package.plans if p.id in keys]
    scores = plan_scores(labels, test_plans, source="test-phase labels")
    by_plan: dict[str, list[float]] = {}
    for (plan_id, _participant), (score, _n) in sorted(scores.items()):
        by_plan.setdefault(plan_id, []).append(score)
    costs = _costs(stored.package, test_plans)
    outcomes = []
    for problem in sorted(publication.plans):
        roles = publication.plans[problem]
        outcomes.append(ProblemOutcome(problem, *(PlanOutcome(roles[r], costs[roles[r]],
                                                              tuple(by_plan.get(roles[r], ())))
                                                  for r in ("explicable", "optimal"))))
    return outcomes, publication, list(labels)


def _costs(package: Any, plans: list[Any]) -> dict[str, int]:
    from planner.grounding import ground

    out: dict[str, int] = {}
    tasks: dict[str, Any] = {}
    for plan in plans:
        task = tasks.get(plan.problem) or tasks.setdefault(plan.problem, ground(package.robot,
                                                                                package.problem(plan.problem).problem))
        out[plan.id] = sum(task.actions[task.action_index[s]].cost for s in plan.steps)
    return out


def write_results(report: ResultsReport, folder: Path) -> list[Path]:
    """results.json, the figures and test_labels.csv in `folder` (created); returns the files."""
    folder.mkdir(parents=True, exist_ok=True)
    written = [folder / "results.json"]
    written[0].write_text(json.dumps(report.as_json(), indent=2, sort_keys=True) + "\n", encoding="utf-8")
    for name, svg in sorted(report.figures.items()):
        (folder / name).write_text(svg, encoding="utf-8")
        written.append(folder / name)
    labels = folder / "test_labels.csv"
    write_labels(report.labels, labels)
    written.append(labels)
    return written
