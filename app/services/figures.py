"""The loop's figures as SVG text (matplotlib, no display needed): the test-phase scores and
costs (the paper's Figures 6 to 9), the score-by-solution-number curve (Figure 5), and the
retrained model's predicted against observed scores.

Figures are drawn on `matplotlib.figure.Figure` objects, never through pyplot's global state,
so concurrent requests and workers cannot interfere; the SVG is reproducible (fixed hash salt,
no date), so exporting twice gives the same files.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

EXPLICABLE, OPTIMAL = "#1b6ca8", "#d1495b"


def new_figure(width: float, height: float) -> Figure:
    # matplotlib is imported when the first figure is drawn, not with the web app: it is about
    # a second of every server's, worker's and command's start otherwise.
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height))


def svg_text(fig: Figure) -> str:
    import matplotlib

    buffer = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": "explicable", "svg.fonttype": "none"}):
        fig.savefig(buffer, format="svg", bbox_inches="tight", metadata={"Date": None})
    return buffer.getvalue()


def scores_figure(problems: Sequence[Mapping[str, Any]]) -> str:
    """Mean test-phase score of the explicable and the optimal plan per problem, 95% CI bars."""
    fig = new_figure(max(6.0, 0.7 * len(problems) + 2), 4.0)
    ax = fig.subplots()
    names = [p["problem"] for p in problems]
    xs = range(len(names))
    for offset, role, colour in ((-0.2, "explicable", EXPLICABLE), (0.2, "optimal", OPTIMAL)):
        means = [p[role]["score"] if p[role]["score"] is not None else 0.0 for p in problems]
        errors = [[m - (p[role]["ci95"] or [m, m])[0] for m, p in zip(means, problems)],
                  [(p[role]["ci95"] or [m, m])[1] - m for m, p in zip(means, problems)]]
        ax.bar([x + offset for x in xs], means, width=0.4, color=colour, label=f"{role} plan",
               yerr=errors, capsize=3)
    ax.set_xticks(list(xs), names, rotation=45, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("mean explicability score (95% CI)")
    ax.set_title("Test phase: explicable against optimal plans")
    ax.legend(loc="lower right")
    return svg_text(fig)


def costs_figure(problems: Sequence[Mapping[str, Any]]) -> str:
    """Cost of the explicable and the optimal plan per problem (the price of explicability)."""
    fig = new_figure(max(6.0, 0.7 * len(problems) + 2), 3.5)
    ax = fig.subplots()
    names = [p["problem"] for p in problems]
    xs = range(len(names))
    for offset, role, colour in ((-0.2, "explicable", EXPLICABLE), (0.2, "optimal", OPTIMAL)):
        ax.bar([x + offset for x in xs], [p[role]["cost"] for p in problems], width=0.4, color=colour,
               label=f"{role} plan")
    ax.set_xticks(list(xs), names, rotation=45, ha="right")
    ax.set_ylabel("plan cost")
    ax.set_title("Cost of each test-phase plan")
    ax.legend(loc="lower right")
    return svg_text(fig)


def curve_figure(curves: Mapping[str, Sequence[Sequence[float]]]) -> str:
    """Best score so far against solution number, one line per problem (the paper's Figure 5)."""
    fig = new_figure(6.5, 4.0)
    ax = fig.subplots()
    for name, points in sorted(curves.items()):
        if points:
            ax.plot([p[0] for p in points], [p[2] for p in points], label=name, linewidth=1.2)
    ax.set_xscale("log")
    ax.set_xlabel("solution number")
    ax.set_ylabel("best predicted score so far")
    ax.set_title("Reconciliation search: explicability by solution")
    if curves:
        ax.legend(fontsize=6, ncol=2, loc="lower right")
    return svg_text(fig)


def predicted_observed_figure(points: Sequence[Mapping[str, Any]]) -> str:
    """The retrained model's predicted score against the observed one, per (plan, participant)."""
    fig = new_figure(4.5, 4.5)
    ax = fig.subplots()
    ax.scatter([p["observed"] for p in points], [p["predicted"] for p in points], s=12, alpha=0.6,
               color=EXPLICABLE)
    ax.plot([0, 1], [0, 1], color="#777777", linewidth=1, linestyle="--")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("observed score")
    ax.set_ylabel("predicted score")
    ax.set_title("Model fit on its training samples")
    return svg_text(fig)
