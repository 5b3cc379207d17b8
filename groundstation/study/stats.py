"""The statistics of the study report, as plain functions of numbers.

- mean ± sd: the sample standard deviation (ddof = 1), as group results are usually given; it
  is undefined (NaN) for fewer than two values.
- Kruskal–Wallis (``scipy.stats.kruskal``) between the conditions, as the reference paper uses
  it: the conditions' values are treated as independent groups. A group without values is left
  out; with fewer than two groups left, or when every value is the same, there is no test
  (None). (Each participant flies every condition, so the samples are in fact paired; a
  Wilcoxon signed-rank or Friedman test would use that. The paper's test is kept so that the
  numbers compare.)
- Learning rate of one participant in one condition: ``100 * (t_first - t_last) / t_first``,
  per cent, with t_first the time of their first run and t_last the time of their last run in
  that condition; positive means faster after training. The condition's rate is the mean (and
  sd) over the participants who completed both runs. Beside it, the rate of the group means,
  ``100 * (1 - mean(t_last) / mean(t_first))``. (The paper's "H reduced their time by 13.1 %,
  R by 7.0 %": the rate of its group means is 12.5 % and 6.9 %, so its figures are likely
  means of per-participant rates; both are reported.)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MeanSd:
    n: int
    mean: float
    sd: float

    def text(self, digits: int = 1) -> str:
        if self.n == 0:
            return "-"
        if self.n == 1 or not math.isfinite(self.sd):
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} ± {self.sd:.{digits}f}"


def finite(values: Iterable[float | None]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(v)]


def mean_sd(values: Iterable[float | None]) -> MeanSd:
    v = np.array(finite(values))
    if len(v) == 0:
        return MeanSd(0, math.nan, math.nan)
    return MeanSd(len(v), float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else math.nan)


def kruskal_p(groups: Sequence[Iterable[float | None]]) -> float | None:
    """The Kruskal–Wallis p-value between the groups, or None when there is no test to make."""
    from scipy.stats import kruskal

    kept = [finite(g) for g in groups]
    kept = [g for g in kept if g]
    if len(kept) < 2 or len({x for g in kept for x in g}) < 2:
        return None
    return float(kruskal(*kept).pvalue)


def learning_rate(t_first: float, t_last: float) -> float:
    return 100.0 * (t_first - t_last) / t_first


@dataclass(frozen=True)
class Learning:
    per_participant: MeanSd  # of the participants' rates, %
    of_means: float  # rate of the group means, % (NaN without data)


def group_learning(pairs: Sequence[tuple[float | None, float | None]]) -> Learning:
    """``pairs``: (t_first, t_last) per participant; a pair with a missing time is left out."""
    both = [(a, b) for a, b in pairs if a is not None and b is not None and a > 0]
    rates = [learning_rate(a, b) for a, b in both]
    if not both:
        return Learning(mean_sd([]), math.nan)
    first = float(np.mean([a for a, _ in both]))
    last = float(np.mean([b for _, b in both]))
    return Learning(mean_sd(rates), learning_rate(first, last))


def choice_counts(answers: Iterable[str | None], choices: Sequence[str]) -> dict[str, int]:
    """How many participants gave each answer, in the question's order (zeros included)."""
    counts = dict.fromkeys(choices, 0)
    for a in answers:
        if a in counts:
            counts[a] += 1
    return counts
