"""The pilot's report: did the study, as designed, recover M_H* and produce plans people prefer?

`report.json` is the contract (the issue names its keys): `questions` (per question `id`,
`true_answer` — what M_H* implies, null where it does not decide —, `kept_answer` — null when the
question was dropped —, `recovered`), `edits` (M_H*'s changes from the base M_H recovered,
missed, wrongly added, and those no answer can express), `heldout_r2`, `problems` and `wilcoxon`
exactly as the study's results give them, and `seconds` per stage with `total`. A question counts
as recovered when the kept answer is the implied one, or, where M_H* decides nothing, when no
answer was kept. `report.html` lays the same out for a person, with the results' figures.
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planner.truth import EditRecovery

__all__ = ["PilotReport", "question_rows", "write_report"]


def question_rows(question_ids: Sequence[str], implied: Mapping[str, str | None],
                  kept: Mapping[str, str]) -> list[dict[str, Any]]:
    """One row per question: the true answer, the kept one, and whether they agree."""
    rows = []
    for qid in question_ids:
        true_answer, kept_answer = implied.get(qid), kept.get(qid)
        rows.append({"id": qid, "true_answer": true_answer, "kept_answer": kept_answer,
                     "recovered": kept_answer == true_answer})
    return rows


@dataclass
class PilotReport:
    study: str
    settings: dict[str, Any]
    questions: list[dict[str, Any]]
    edits: EditRecovery
    heldout_r2: float | None
    results: dict[str, Any]                      # the study's results.json
    seconds: dict[str, float] = field(default_factory=dict)
    figures: dict[str, str] = field(default_factory=dict)   # title -> SVG text

    def as_json(self) -> dict[str, Any]:
        decided = [q for q in self.questions if q["true_answer"] is not None]
        return {
            "study": self.study, "settings": self.settings, "questions": self.questions,
            "questions_recovered": sum(q["recovered"] for q in decided), "questions_decided": len(decided),
            "edits": {"recovered": list(self.edits.recovered), "missed": list(self.edits.missed),
                      "wrongly_added": list(self.edits.wrongly_added),
                      "not_expressible": list(self.edits.not_expressible)},
            "heldout_r2": self.heldout_r2,
            "problems": self.results.get("problems", []),
            "wilcoxon": self.results.get("wilcoxon", {"statistic": None, "p_value": None}),
            "comparison": self.results.get("comparison"),
            "seconds": {**self.seconds, "total": sum(self.seconds.values())},
        }


def write_report(report: PilotReport, folder: Path) -> tuple[Path, Path]:
    """Write `report.json` and `report.html` into `folder`; both paths."""
    folder.mkdir(parents=True, exist_ok=True)
    data = report.as_json()
    json_path, html_path = folder / "report.json", folder / "report.html"
    json_path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    html_path.write_text(_html(data, report.figures), encoding="utf-8")
    return json_path, html_path


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    if isinstance(value, list | tuple) and len(value) == 2 and all(isinstance(v, float) for v in value):
        return f"[{value[0]:.{digits}f}, {value[1]:.{digits}f}]"
    return html.escape(str(value))


def _table(caption: str, head: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    cells = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in row) + "</tr>" for row in rows)
    header = "".join(f'<th scope="col">{html.escape(h)}</th>' for h in head)
    return f"<table><caption>{html.escape(caption)}</caption><thead><tr>{header}</tr></thead><tbody>{cells}</tbody></table>"


def _list(title: str, items: Sequence[str]) -> str:
    body = "".join(f"<li><code>{html.escape(i)}</code></li>" for i in items) or "<li>none</li>"
    return f"<h3>{html.escape(title)} ({len(items)})</h3><ul>{body}</ul>"


def _html(data: dict[str, Any], figures: Mapping[str, str]) -> str:
    s = data["settings"]
    questions = _table("Questions: the answer M_H* implies against the answer the study kept",
                       ["question", "true answer", "kept answer", "recovered"],
                       [[q["id"], q["true_answer"], q["kept_answer"], "yes" if q["recovered"] else "no"]
                        for q in data["questions"]])
    problems = _table("Test problems: mean explicability score (95% CI, participants) and cost",
                      ["problem", "same plan", "explicable score", "explicable CI", "n", "explicable cost",
                       "optimal score", "optimal CI", "n", "optimal cost"],
                      [[p["problem"], "yes" if p["same_plan"] else "no",
                        p["explicable"]["score"], p["explicable"]["ci95"], p["explicable"]["n"], p["explicable"]["cost"],
                        p["optimal"]["score"], p["optimal"]["ci95"], p["optimal"]["n"], p["optimal"]["cost"]]
                       for p in data["problems"]])
    seconds = _table("Wall time per stage (seconds)", ["stage", "seconds"],
                     [[k, float(v)] for k, v in data["seconds"].items()])
    edits = data["edits"]
    figure_html = "".join(f"<figure>{svg}<figcaption>{html.escape(title)}</figcaption></figure>"
                          for title, svg in figures.items())
    w = data["wilcoxon"]
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Pilot of {html.escape(data['study'])}</title>
<style>body{{font-family:system-ui,sans-serif;max-width:70rem;margin:2rem auto;padding:0 1rem;color:#1a1a1a}}
table{{border-collapse:collapse;margin:1rem 0}}td,th{{border:1px solid #999;padding:.25rem .5rem;text-align:left}}
caption{{text-align:left;font-weight:600;margin-bottom:.25rem}}figure svg{{max-width:100%;height:auto}}</style>
</head><body><main>
<h1>Pilot of the {html.escape(data['study'])} study</h1>
<p>{_fmt(s.get('participants'))} training and {_fmt(s.get('test_participants'))} test participants, noise
{_fmt(s.get('noise'))}, seed {_fmt(s.get('seed'))}; true human model: {_fmt(s.get('true_human'))}.</p>
<h2>Human model recovery</h2>
<p>{data['questions_recovered']} of the {data['questions_decided']} questions that M_H* decides were recovered.</p>
{questions}
{_list("Changes recovered", edits["recovered"])}{_list("Changes missed", edits["missed"])}
{_list("Changes added wrongly", edits["wrongly_added"])}
{_list("Changes no answer of the questionnaire can express", edits["not_expressible"])}
<h2>Explicability model</h2><p>Held-out R²: {_fmt(data['heldout_r2'])}</p>
<h2>Test phase</h2>{problems}
<p>Wilcoxon signed-rank test: statistic {_fmt(w.get('statistic'))}, p = {_fmt(w.get('p_value'), 4)}.</p>
{figure_html}
<h2>Time</h2>{seconds}
</main></body></html>
"""
