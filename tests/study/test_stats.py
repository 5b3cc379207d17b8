"""The report's statistics against scipy on known data and against values worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from groundstation.study.stats import choice_counts, group_learning, kruskal_p, learning_rate, mean_sd


def test_kruskal_matches_scipys_documented_examples():
    # scipy.stats.kruskal's own docstring examples (H = 0.2727, p = 0.6015; H = 7.0, p = 0.0302)
    assert kruskal_p([[1, 3, 5, 7, 9], [2, 4, 6, 8, 10]]) == pytest.approx(0.6015081344405895, abs=1e-12)
    assert kruskal_p([[1, 1, 1], [2, 2, 2], [2, 2]]) == pytest.approx(0.0301973834223185, abs=1e-12)


def test_kruskal_matches_scipy_on_random_groups_with_ties_and_gaps():
    rng = np.random.default_rng(4)
    for _ in range(20):
        groups = [list(np.round(rng.gamma(4.0, 20.0, size=rng.integers(3, 9)), 0)) for _ in range(rng.integers(2, 4))]
        expected = stats.kruskal(*groups).pvalue
        # missing values (a trial that did not complete) are left out, not counted as zero
        with_gaps: list[list[float | None]] = [[*g, None, math.nan] for g in groups]
        assert kruskal_p(with_gaps) == pytest.approx(expected, rel=1e-12)


def test_kruskal_by_hand():
    # H {30, 40} vs R {20, 24}: ranks R 1, 2; H 3, 4. H = 12/(4*5) (3^2/2 + 7^2/2) - 3*5 = 2.4,
    # chi-square with 1 degree of freedom: p = erfc(sqrt(2.4 / 2)).
    assert kruskal_p([[30, 40], [20, 24]]) == pytest.approx(math.erfc(math.sqrt(1.2)), rel=1e-9)
    # with a tie: {1, 2} vs {0, 1}: ranks 2.5, 4 | 1, 2.5; H = 0.6 (6.5^2/2 + 3.5^2/2) - 15 = 1.35,
    # tie correction 1 - (2^3 - 2)/(4^3 - 4) = 0.9, H' = 1.5, p = erfc(sqrt(0.75)).
    assert kruskal_p([[1, 2], [0, 1]]) == pytest.approx(math.erfc(math.sqrt(0.75)), rel=1e-9)


def test_kruskal_without_a_test_to_make():
    assert kruskal_p([[1.0, 2.0], []]) is None  # one group left
    assert kruskal_p([[None], [3.0]]) is None
    assert kruskal_p([[5.0, 5.0], [5.0]]) is None  # all equal: H is undefined


def test_mean_sd_is_the_sample_sd():
    v = [86.6, 120.1, 80.6, 105.1, 99.0]
    m = mean_sd(v)
    assert m.n == 5 and m.mean == pytest.approx(stats.tmean(v)) and m.sd == pytest.approx(stats.tstd(v))
    assert mean_sd([30.0, 40.0]).sd == pytest.approx(5 * math.sqrt(2))  # by hand
    one = mean_sd([12.0, None])
    assert one.n == 1 and one.mean == 12.0 and math.isnan(one.sd) and one.text() == "12.0"
    assert mean_sd([]).n == 0 and mean_sd([]).text() == "-"
    assert mean_sd([120.14, 44.46, 100.0]).text() == "88.2 ± 39.2"  # sqrt(3072.59 / 2)


def test_learning_rate_by_hand_and_the_papers_group_means():
    assert learning_rate(40.0, 30.0) == pytest.approx(25.0)
    assert learning_rate(20.0, 22.0) == pytest.approx(-10.0)  # slower after training
    lr = group_learning([(30.0, 24.0), (40.0, 30.0), (50.0, None)])
    assert lr.per_participant.n == 2
    assert lr.per_participant.mean == pytest.approx(22.5) and lr.per_participant.sd == pytest.approx(2.5 * math.sqrt(2))
    assert lr.of_means == pytest.approx(100 * (1 - 27 / 35))
    # the paper's group means: H 120.1 -> 105.1 s, R 86.6 -> 80.6 s
    assert group_learning([(120.1, 105.1)]).of_means == pytest.approx(12.49, abs=0.01)
    assert group_learning([(86.6, 80.6)]).of_means == pytest.approx(6.93, abs=0.01)
    assert math.isnan(group_learning([]).of_means)


def test_choice_counts_keep_the_questions_order_and_zeros():
    c = choice_counts(["hand", "remote", "hand", None, "maybe"], ["remote", "hand", "no preference"])
    assert list(c.items()) == [("remote", 1), ("hand", 2), ("no preference", 0)]
