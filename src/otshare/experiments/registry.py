"""The named configurations by kind: which kinds there are, and the names of each.

* ``preset``: a complete :class:`~otshare.config.TrainConfig` (:mod:`otshare.experiments.presets`);
* ``suite``: a :class:`~otshare.experiments.suites.Suite` (:mod:`otshare.experiments.suites`);
* ``learner setting``: a :class:`~otshare.agents.settings.LearnerSetting` (:mod:`otshare.agents.settings`);
* ``experiment``: a thesis or beyond experiment of ``otshare reproduce``, by name (its runs:
  :func:`otshare.experiments.reproduce.experiment_specs`);
* ``sizes``: ``full`` or ``quick``, how big the experiments are
  (:class:`~otshare.experiments.thesis_setup.Sizes`);
* ``beyond suite``: a suite's entry in the beyond-the-thesis plan
  (:class:`~otshare.experiments.beyond.BeyondSuite`).

Each name is looked up in one place, beside its definition:
:func:`~otshare.experiments.presets.get_preset`, :func:`~otshare.experiments.suites.get_suite`, :func:`~otshare.agents.settings.learner_setting`
(each miss reads ``unknown suite 'x'; choose one of a, b, c``,
:func:`otshare.experiments.named.unknown`). This module finds the tables by kind for the command
line (its ``--help`` and its errors list the names; :func:`train_defaults` gives the defaults of
``--preset`` and ``--suite``), and nothing in the experiments imports it. The tables are read on
first use.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from otshare.config import TrainConfig

__all__ = ["KINDS", "Kind", "names", "train_defaults"]


@dataclasses.dataclass(frozen=True)
class Kind:
    """A kind of named configuration: what error messages call it and where its table is."""

    name: str
    table: Callable[[], Mapping[str, Any]]


def _presets() -> Mapping[str, Any]:
    from otshare.experiments.presets import PRESETS

    return PRESETS


def _suites() -> Mapping[str, Any]:
    from otshare.experiments.suites import SUITES

    return SUITES


def _learners() -> Mapping[str, Any]:
    from otshare.agents.settings import LEARNER_SETTINGS

    return LEARNER_SETTINGS


def _experiments() -> Mapping[str, Any]:
    from otshare.experiments.reproduce import EXPERIMENTS

    return {name: name for name in EXPERIMENTS}


def _sizes() -> Mapping[str, Any]:
    from otshare.experiments.thesis_setup import SIZES

    return SIZES


def _beyond() -> Mapping[str, Any]:
    from otshare.experiments.beyond import PLAN

    return {entry.suite: entry for entry in PLAN}


KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("preset", _presets),
    Kind("suite", _suites),
    Kind("learner setting", _learners),
    Kind("experiment", _experiments),
    Kind("sizes", _sizes),
    Kind("beyond suite", _beyond),
)}
"""Every kind of named configuration, by the word its error message uses."""


def names(kind: str) -> tuple[str, ...]:
    """The names of ``kind`` (a key of :data:`KINDS`), in the order its table lists them."""
    if kind not in KINDS:
        raise KeyError(f"no kind of named configuration {kind!r}; one of {', '.join(KINDS)}")
    return tuple(KINDS[kind].table())


def train_defaults(kind: str, name: str) -> TrainConfig:
    """The :class:`~otshare.config.TrainConfig` a ``preset`` or a ``suite`` gives as defaults
    (a suite's: :meth:`~otshare.experiments.suites.Suite.train_config`)."""
    if kind == "preset":
        from otshare.experiments.presets import get_preset

        return get_preset(name)
    if kind == "suite":
        from otshare.experiments.suites import get_suite

        return get_suite(name).train_config()
    raise KeyError(f"a {kind} gives no train defaults; only a preset or a suite does")
