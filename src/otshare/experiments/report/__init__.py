"""Build ``report.md`` and its PNG figures from the results of a sweep (no training).

:func:`build_report` reads a sweep directory written by
:func:`otshare.experiments.reproduce.reproduce` (or any directory holding run directories: runs
are recognised from their ``config.json``), aggregates over seeds with 95% stratified bootstrap
CIs (:mod:`otshare.experiments.aggregate`), draws the figures, and puts each of the thesis's
numbers and claims beside ours with a verdict: **reproduced**, **not reproduced** or
**inconclusive**, by the rules written in ``docs/reproduce.md`` (and in
:data:`~otshare.experiments.report.verdicts.VERDICT_TEXTS`). Experiments without results are
reported as "not run". Given a single run directory it writes a short report of that run.

One module per part: :mod:`.common` (loading runs, the document, curves),
:mod:`.verdicts` (the verdict rules), :mod:`.thesis` and :mod:`.thesis_ppo` (the thesis's
experiments), :mod:`.compare` (a comparison of arms), :mod:`.weights` (the sharing weights),
:mod:`.costs` (what runs cost), :mod:`.beyond` (the beyond-the-thesis claims), :mod:`.single`
(one run), :mod:`.build` (the entry point).
"""

from otshare.experiments.report.build import build_report
from otshare.experiments.report.common import Run, load_runs
from otshare.experiments.report.thesis import THESIS_TABLE_4_3, THESIS_TABLE_4_4
from otshare.experiments.report.verdicts import VERDICT_TEXTS, Claim

__all__ = ["THESIS_TABLE_4_3", "THESIS_TABLE_4_4", "VERDICT_TEXTS", "Claim", "Run",
           "build_report", "load_runs"]
