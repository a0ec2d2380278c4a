"""Agreement of the per-action labels: Krippendorff's alpha (nominal), overall and per plan.

The reliability data has one row per participant (the "coder") and one column per (plan, step)
(the "unit"); a participant labelled only the steps of their own plans, so the rest is missing.
Alpha is undefined when fewer than two participants labelled a common unit or when every label
has the same value (no variation to agree on); it is then reported as None with the reason, not
as a number that would mislead.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import krippendorff
import numpy as np


@dataclass(frozen=True)
class Alpha:
    value: float | None
    labels: int                 # labels it rests on (pairable ones: units with two or more labels)
    units: int                  # (plan, step) units with two or more labels
    reason: str | None = None   # why `value` is None


def nominal_alpha(labels: Iterable[tuple[str, object, int]]) -> Alpha:
    """Alpha of `labels`, each (participant, unit, value 0/1)."""
    coders: dict[str, int] = {}
    units: dict[object, int] = {}
    cells: dict[tuple[int, int], int] = {}
    for participant, unit, value in labels:
        row = coders.setdefault(participant, len(coders))
        column = units.setdefault(unit, len(units))
        cells[(row, column)] = value
    per_unit: dict[int, int] = {}
    for _, column in cells:
        per_unit[column] = per_unit.get(column, 0) + 1
    pairable = {c for c, n in per_unit.items() if n >= 2}
    used = sum(n for c, n in per_unit.items() if c in pairable)
    if not pairable:
        return Alpha(None, used, 0, "no action was labelled by two participants yet")
    values = {v for (_, c), v in cells.items() if c in pairable}
    if len(values) < 2:
        return Alpha(None, used, len(pairable), "every label has the same value")
    matrix = np.full((len(coders), len(units)), np.nan)
    for (row, column), value in cells.items():
        matrix[row, column] = value
    value = float(krippendorff.alpha(reliability_data=matrix, level_of_measurement="nominal"))
    if not math.isfinite(value):
        return Alpha(None, used, len(pairable), "undefined for these labels")
    return Alpha(value, used, len(pairable))
