"""The study's power curve: the same pilot at several participant counts and seeds.

How many people to recruit is the question a pilot answers best: run it at N = 5, 10, 20, 40
(and K seeds each) and see how question recovery, the held-out R^2 and the score gap between the
explicable and the optimal plans grow with N. Every run is an independent pilot (own server, own
database), so runs can go in parallel.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import Any

from app.pilot.run import PilotConfig, run_pilot

__all__ = ["power_curve", "run_sweep", "summarise"]

MEASURES = (("question_recovery", "questions recovered (share of those M_H* decides)"),
            ("heldout_r2", "held-out R²"),
            ("score_gap", "mean score gap, explicable − optimal"))


def summarise(report: dict[str, Any]) -> dict[str, float | None]:
    """The three measures of one pilot's report."""
    decided = report.get("questions_decided") or 0
    gaps = [p["difference"] for p in report.get("problems", [])
            if not p.get("same_plan") and p.get("difference") is not None]
    return {"question_recovery": report["questions_recovered"] / decided if decided else None,
            "heldout_r2": report.get("heldout_r2"),
            "score_gap": statistics.fmean(gaps) if gaps else None}


def run_sweep(config: PilotConfig, counts: Sequence[int], *, seeds: int = 1, parallel: int = 1,
              on_run: Callable[[int, int, dict[str, Any]], None] | None = None,
              search_seconds: float = 60.0) -> dict[str, Any]:
    """One pilot per (count, seed) under `config.out/n{count}-s{seed}`; `sweep.json` and
    `sweep.svg` in `config.out`."""
    runs = [(n, config.seed + k) for n in counts for k in range(seeds)]

    def one(run: tuple[int, int]) -> dict[str, Any]:
        n, seed = run
        report = run_pilot(replace(config, participants=n, seed=seed, out=config.out / f"n{n}-s{seed}"),
                           search_seconds=search_seconds)
        if on_run is not None:
            on_run(n, seed, report)
        return {"participants": n, "seed": seed, **summarise(report), "seconds": report["seconds"]["total"]}

    with ThreadPoolExecutor(max_workers=max(1, parallel)) as pool:
        rows = list(pool.map(one, runs))
    data = {"study": config.study.name, "counts": list(counts), "seeds": seeds, "runs": rows}
    config.out.mkdir(parents=True, exist_ok=True)
    (config.out / "sweep.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    (config.out / "sweep.svg").write_text(power_curve(rows), encoding="utf-8")
    return data


def power_curve(rows: Sequence[dict[str, Any]]) -> str:
    """Each measure's mean over seeds (with min-max bars) against the number of participants, as SVG."""
    from app.services.figures import new_figure, svg_text

    counts = sorted({r["participants"] for r in rows})
    fig = new_figure(10, 3.2)
    for i, (key, title) in enumerate(MEASURES):
        ax = fig.add_subplot(1, len(MEASURES), i + 1)
        means, low, high = [], [], []
        for n in counts:
            values = [r[key] for r in rows if r["participants"] == n and r[key] is not None]
            m = statistics.fmean(values) if values else float("nan")
            means.append(m)
            low.append(m - min(values) if values else 0.0)
            high.append(max(values) - m if values else 0.0)
        ax.errorbar(counts, means, yerr=[low, high], marker="o", capsize=3)
        ax.set_xlabel("training participants")
        ax.set_title(title, fontsize=9)
        ax.set_xticks(counts)
    fig.tight_layout()
    return svg_text(fig)
