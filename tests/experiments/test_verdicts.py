"""Every outcome of every verdict rule, on hand-made intervals and counts."""

import pytest

from otshare.experiments.aggregate import CI
from otshare.experiments.report.verdicts import (
    MARGIN,
    VERDICTS,
    combine,
    compare_pair,
    count_some,
    greater,
    holds,
    same_order,
    within,
)


@pytest.mark.parametrize(
    "ci, margin, verdict",
    [
        (CI(0.3, 0.1, 0.5), MARGIN, "reproduced"),        # the whole interval above 0
        (CI(0.0, -0.2, 0.01), MARGIN, "not reproduced"),  # no advantage beyond the margin
        (CI(-0.5, -0.9, -0.1), MARGIN, "not reproduced"),  # clearly the other way round
        (CI(0.05, -0.01, 0.1), MARGIN, "inconclusive"),   # could be either
        (CI(0.0, -0.1, 0.015), MARGIN, "not reproduced"),  # high inside (0, margin): negligible
        (CI(0.0, -0.1, 0.015), 0.0, "inconclusive"),      # margin 0: any possible gain counts
        (CI(0.0, -0.1, 0.025), MARGIN, "inconclusive"),   # high beyond the margin
        (CI(0.0, 0.0, 0.01), MARGIN, "not reproduced"),   # low must be > 0, not >= 0
    ],
)
def test_greater(ci, margin, verdict):
    assert greater(ci, margin) == verdict


@pytest.mark.parametrize(
    "ci, verdict",
    [
        (CI(0.5, 0.4, 0.6), "reproduced"),
        (CI(0.5, 0.35, 0.65), "reproduced"),  # the bounds themselves are inside
        (CI(0.9, 0.8, 0.95), "not reproduced"),
        (CI(0.1, 0.0, 0.2), "not reproduced"),
        (CI(0.6, 0.5, 0.7), "inconclusive"),
        (CI(0.5, 0.2, 0.8), "inconclusive"),
    ],
)
def test_within(ci, verdict):
    assert within(ci, 0.35, 0.65) == verdict


def test_within_a_band_around_zero_keeps_the_signs():
    assert within(CI(-0.05, -0.08, 0.02), -0.1, 0.1) == "reproduced"
    assert within(CI(-0.3, -0.4, -0.2), -0.1, 0.1) == "not reproduced"
    assert within(CI(0.3, 0.2, 0.4), -0.1, 0.1) == "not reproduced"


@pytest.mark.parametrize(
    "hits, n, verdict",
    [(1, 3, "reproduced"), (0, 15, "not reproduced"), (0, 20, "not reproduced"),
     (0, 14, "inconclusive")],
)
def test_count_some(hits, n, verdict):
    assert count_some(hits, n) == verdict


def test_order_and_exact_rules():
    assert same_order(["a", "b", "c"], ["a", "b", "c"]) == "reproduced"
    assert same_order(["b", "a", "c"], ["a", "b", "c"]) == "not reproduced"
    assert holds(True) == "reproduced" and holds(False) == "not reproduced"


@pytest.mark.parametrize(
    "parts, verdict",
    [
        (["reproduced", "reproduced"], "reproduced"),
        (["reproduced", "inconclusive"], "inconclusive"),
        (["inconclusive", "not reproduced"], "not reproduced"),
        (["reproduced", "not reproduced"], "not reproduced"),
    ],
)
def test_combine(parts, verdict):
    assert combine(parts) == verdict


def test_every_rule_can_give_every_verdict_it_names():
    seen = {greater(CI(1, 0.5, 1.5)), greater(CI(0, -1, 0)), greater(CI(0, -1, 1)),
            within(CI(0.5, 0.4, 0.6), 0, 1), within(CI(2, 1.5, 2.5), 0, 1),
            within(CI(1, 0.5, 1.5), 0, 1)}
    assert seen == set(VERDICTS)


@pytest.mark.parametrize(
    "ci, verdict",
    [
        (CI(0.0, -0.01, 0.02), "reproduced"),       # any loss is within the margin
        (CI(0.3, 0.1, 0.5), "reproduced"),          # better
        (CI(-0.2, -0.3, -0.1), "not reproduced"),   # clearly worse
        (CI(-0.02, -0.05, 0.01), "inconclusive"),   # could be worse beyond the margin
        (CI(-0.05, -0.1, -0.03), "not reproduced"),
        (CI(-0.01, -0.019, 0.0), "reproduced"),     # the margin's sign: -0.019 > -0.02
        (CI(-0.03, -0.04, -0.021), "not reproduced"),  # high < -margin
    ],
)
def test_not_worse(ci, verdict):
    from otshare.experiments.report.verdicts import not_worse

    assert not_worse(ci, MARGIN) == verdict


def test_above():
    from otshare.experiments.report.verdicts import above

    assert above(CI(0.7, 0.6, 0.8), 0.5) == "reproduced"
    assert above(CI(0.3, 0.2, 0.4), 0.5) == "not reproduced"
    assert above(CI(0.5, 0.4, 0.6), 0.5) == "inconclusive"


@pytest.mark.parametrize(
    "ci, verdict",
    [
        (CI(0.3, 0.1, 0.5), "A > B"),
        (CI(-0.3, -0.5, -0.1), "B > A"),
        (CI(0.0, -0.1, 0.1), "inconclusive"),      # undecided either way
        (CI(0.05, -0.01, 0.1), "inconclusive"),    # A may be better, B is not beyond the margin
        (CI(-0.05, -0.1, 0.01), "inconclusive"),   # the reverse
        (CI(0.0, -0.01, 0.015), "A ~ B"),  # no difference beyond the margin
    ],
)
def test_pair_verdict_reads_the_interval_in_both_directions(ci, verdict):
    assert compare_pair(ci, "A", "B") == verdict
