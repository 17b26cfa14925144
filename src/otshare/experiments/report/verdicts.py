"""The verdict rules of every report: a claim, the evidence, and reproduced / not / inconclusive.

Each rule is a pure function of a confidence interval (or counts) and returns one of
:data:`VERDICTS`; :data:`VERDICT_TEXTS` states them in words for the reports and
``docs/reproduce.md``. (A verdict rule is not a sharing rule: those are
:data:`otshare.sharing.RULES`.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from otshare.experiments import aggregate as agg

VERDICTS = ("reproduced", "not reproduced", "inconclusive")
MARGIN = 0.02
"""Advantage in return below which a difference counts as negligible (2% of the best reward)."""
SAME = 0.1
"""Half-width of the band of returns counted as "the same performance"."""
MIN_SEEDS = 3
"""Seeds (runs per task) an arm needs before a comparison computes its intervals and verdicts.

With 2 seeds a stratified bootstrap can draw only 3 distinct samples of each task (both seeds
once, or one of them twice), so the 95% percentile interval is at most the range of two values;
in a simulation (docs/compare.md) such intervals held the true difference far less often than
95%. From 3 seeds on every task has 10 distinct resamples and the intervals come close enough to
their nominal coverage to decide a pair; fewer seeds give the numbers, not a verdict."""

COMPARE_VERDICT_TEXT = (
    "d = A - B with its 95% CI: A > B if CI low > 0 (B > A if CI high < 0); A ~ B if the CI lies "
    "inside (-margin, margin) (no difference beyond a negligible margin); else inconclusive")
"""The rule of a comparison's pairwise verdicts, in words (compare.md states it)."""

PROTECT_TEXT = (
    "per task, d = AUC(rule) - AUC(baseline) with its 95% CI over seeds; the rule hurts a task if "
    "the CI lies wholly below -margin; a task is shown not hurt if its CI lies wholly above "
    "-margin; the rule protects only if every task is shown not hurt, and where it hurts none "
    "but some are not shown either way the verdict says how many were")
"""The protection verdict, in words (compare.md states it). No task shown hurt is not
protection: with wide intervals nothing is shown either way."""

ALONE_TEXT = (
    "the stronger baseline is the one of none and the matched baseline (none with as many "
    "own-data updates per round as a sharing round makes) with the higher mean AUC; a sharing "
    "rule helps if the CI of its AUC minus the stronger baseline's lies above 0, is behind "
    "training alone if it lies below 0, gains only by its extra updates if it beats none but "
    "not the stronger matched baseline, is level with training alone if the CI lies inside "
    "(-margin, margin); else inconclusive")
"""The verdict of a sharing rule against training alone (:func:`against_alone`), in words."""

VERDICT_TEXTS: dict[str, str] = {
    "greater": "claim A > B: d = A - B with its 95% CI; reproduced if CI low > 0; not reproduced "
               "if CI high < margin (no advantage beyond a negligible margin); else inconclusive",
    "within": "claim value in [lo, hi]: reproduced if the 95% CI lies inside [lo, hi]; not "
              "reproduced if it lies entirely outside; else inconclusive",
    "count": "claim 'some agents fail': reproduced if at least one agent's return is < 0.1; not "
             "reproduced if none fails among >= 15 agents; inconclusive if none fails among fewer",
    "order": "claim an ordering of point values: reproduced if our values have the same order, "
             "else not reproduced",
    "not_worse": "claim A is not worse than B: d = A - B with its 95% CI; holds if CI low > "
                 "-margin (any loss is negligible); does not hold if CI high < -margin; else "
                 "inconclusive",
    "above": "claim a value exceeds a threshold: holds if the 95% CI lies above it, does not "
             "hold if it lies below, else inconclusive",
}


@dataclass
class Claim:
    """A thesis claim, the thesis's evidence, our measurement and the verdict."""

    section: str
    claim: str
    thesis: str
    ours: str
    verdict: str
    rule: str


def not_computed(n_seeds: int, min_seeds: int = MIN_SEEDS) -> str:
    """The verdict (and interval) of a comparison with fewer than ``min_seeds`` seeds.

    >>> not_computed(1)
    'not computed (1 seed; a verdict needs at least 3)'
    """
    return (f"not computed ({n_seeds} seed{'' if n_seeds == 1 else 's'}; a verdict needs at "
            f"least {min_seeds})")


def compare_pair(ci: agg.CI, a: str, b: str, margin: float = MARGIN) -> str:
    """A comparison's verdict on the CI of ``d = A - B`` (:data:`COMPARE_VERDICT_TEXT`):
    ``"A > B"``, ``"B > A"``, ``"A ~ B"`` or ``"inconclusive"``, with the arms' names.

    Examples
    --------
    >>> [compare_pair(agg.CI(*ci), "ot", "none") for ci in
    ...  [(0.3, 0.1, 0.5), (-0.3, -0.5, -0.1), (0.0, -0.01, 0.01), (0.0, -0.1, 0.1)]]
    ['ot > none', 'none > ot', 'ot ~ none', 'inconclusive']
    """
    if ci.low > 0:
        return f"{a} > {b}"
    if ci.high < 0:
        return f"{b} > {a}"
    if -margin < ci.low and ci.high < margin:
        return f"{a} ~ {b}"
    return "inconclusive"


NOT_SHOWN_HURT = "no task shown hurt"
"""The start of the protection verdict where no task is shown hurt and not every task is shown
not hurt (:func:`protects`)."""


def protects(per_task: Sequence[agg.CI], tasks: Sequence[str],
             margin: float = MARGIN) -> tuple[str, int]:
    """The protection verdict (:data:`PROTECT_TEXT`) from the CIs of ``AUC(rule) -
    AUC(baseline)``, one per task: ``"hurts <tasks>"`` (some CI wholly below ``-margin``),
    ``"protects"`` (every CI wholly above it) or ``"no task shown hurt (k of n shown not
    hurt)"``; and how many tasks are shown not hurt.

    >>> protects([agg.CI(0.0, -0.01, 0.1), agg.CI(0.1, 0.0, 0.2)], ["a", "b"])
    ('protects', 2)
    >>> protects([agg.CI(0.0, -0.1, 0.1), agg.CI(0.1, 0.0, 0.2)], ["a", "b"])
    ('no task shown hurt (1 of 2 shown not hurt)', 1)
    >>> protects([agg.CI(-0.2, -0.3, -0.1), agg.CI(0.0, -0.01, 0.01)], ["a", "b"])
    ('hurts a', 1)
    """
    hurt = [t for ci, t in zip(per_task, tasks) if ci.high < -margin]
    shown = sum(ci.low > -margin for ci in per_task)
    if hurt:
        return "hurts " + ", ".join(hurt), shown
    if shown == len(per_task):
        return "protects", shown
    return f"{NOT_SHOWN_HURT} ({shown} of {len(per_task)} shown not hurt)", shown


def against_alone(vs_none: agg.CI, vs_matched: agg.CI | None, matched_is_stronger: bool,
                  margin: float = MARGIN) -> str:
    """The verdict of a sharing rule against training alone (:data:`ALONE_TEXT`) from the CIs of
    its AUC minus ``none``'s and minus the matched baseline's (None where the comparison has
    none: the verdict then says that it was not checked), judged against the stronger of the
    two: ``helps``, ``behind training alone``, ``gains only by its extra updates``, ``level with
    training alone`` or ``inconclusive``.

    >>> up, flat, down = agg.CI(0.1, 0.05, 0.15), agg.CI(0.0, -0.01, 0.01), agg.CI(-.1, -.2, -.05)
    >>> against_alone(up, up, True), against_alone(up, flat, True), against_alone(up, down, True)
    ('helps', 'gains only by its extra updates', 'behind training alone')
    >>> against_alone(up, flat, False)  # the extra updates do worse: none is the one to beat
    'helps'
    >>> against_alone(down, flat, False), against_alone(flat, up, False)
    ('behind training alone', 'level with training alone')
    >>> against_alone(up, None, False)
    'helps (not checked against as many own-data updates)'
    """
    if vs_matched is None:
        verdict = against_alone(vs_none, vs_none, False, margin)
        return f"{verdict} (not checked against as many own-data updates)"
    stronger = vs_matched if matched_is_stronger else vs_none
    if stronger.low > 0:
        return "helps"
    if stronger.high < 0:
        return "behind training alone"
    if vs_none.low > 0:  # above none, not above the stronger matched baseline
        return "gains only by its extra updates"
    if -margin < stronger.low and stronger.high < margin:
        return "level with training alone"
    return "inconclusive"


def greater(ci: agg.CI, margin: float = MARGIN) -> str:
    """Claim ``A > B`` from the CI of ``d = A - B``: reproduced if ``low > 0``, not reproduced if
    ``high < margin`` (no advantage beyond a negligible margin), else inconclusive.

    >>> greater(agg.CI(0.3, 0.1, 0.5)), greater(agg.CI(0.0, -0.2, 0.01)), greater(agg.CI(0, -0.1, 0.1))
    ('reproduced', 'not reproduced', 'inconclusive')
    """
    if ci.low > 0:
        return "reproduced"
    if ci.high < margin:
        return "not reproduced"
    return "inconclusive"


def not_worse(ci: agg.CI, margin: float = MARGIN) -> str:
    """Claim ``A >= B - margin`` from the CI of ``d = A - B``: reproduced if ``low > -margin``,
    not reproduced if ``high < -margin``, else inconclusive.

    >>> not_worse(agg.CI(0.0, -0.01, 0.02)), not_worse(agg.CI(-0.2, -0.3, -0.1))
    ('reproduced', 'not reproduced')
    """
    if ci.low > -margin:
        return "reproduced"
    if ci.high < -margin:
        return "not reproduced"
    return "inconclusive"


def above(ci: agg.CI, threshold: float) -> str:
    """Claim ``value > threshold``: reproduced if the CI lies above, not reproduced if below."""
    if ci.low > threshold:
        return "reproduced"
    if ci.high < threshold:
        return "not reproduced"
    return "inconclusive"


def within(ci: agg.CI, lo: float, hi: float) -> str:
    """Claim ``value in [lo, hi]``: reproduced if the CI lies inside, not reproduced if it lies
    entirely outside, else inconclusive."""
    if lo <= ci.low and ci.high <= hi:
        return "reproduced"
    if ci.high < lo or ci.low > hi:
        return "not reproduced"
    return "inconclusive"


def count_some(hits: int, n: int, min_n: int = 15) -> str:
    """Claim "it happens in some runs": reproduced if ``hits > 0``; not reproduced if it never
    happened among at least ``min_n`` runs; inconclusive if it never happened among fewer."""
    if hits > 0:
        return "reproduced"
    return "not reproduced" if n >= min_n else "inconclusive"


def same_order(ours: Sequence, theirs: Sequence) -> str:
    """Claim an ordering: reproduced if ``ours`` lists the items in the order of ``theirs``."""
    return "reproduced" if list(ours) == list(theirs) else "not reproduced"


def holds(condition: bool) -> str:
    """A claim about exact values (no randomness): reproduced if ``condition`` holds."""
    return "reproduced" if condition else "not reproduced"


def combine(verdicts: Sequence[str]) -> str:
    """Several conditions of one claim: reproduced if all are, not reproduced if any is not,
    else inconclusive."""
    if all(v == "reproduced" for v in verdicts):
        return "reproduced"
    if any(v == "not reproduced" for v in verdicts):
        return "not reproduced"
    return "inconclusive"
