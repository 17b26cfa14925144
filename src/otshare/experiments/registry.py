"""The one place to look up a named configuration, by kind and name.

* ``preset``: a complete :class:`~otshare.config.TrainConfig` (:mod:`otshare.experiments.presets`);
* ``suite``: a :class:`~otshare.experiments.suites.Suite` (:mod:`otshare.experiments.suites`);
* ``learner setting``: a :class:`~otshare.agents.settings.LearnerSetting` (:mod:`otshare.agents.settings`);
* ``experiment``: a thesis or beyond experiment of ``otshare reproduce``, by name (its runs:
  :func:`otshare.experiments.reproduce.experiment_specs`);
* ``sizes``: ``full`` or ``quick``, how big the experiments are
  (:class:`~otshare.experiments.reproduce.Sizes`);
* ``beyond suite``: a suite's entry in the beyond-the-thesis plan
  (:class:`~otshare.experiments.beyond.BeyondSuite`).

The definitions stay beside what they configure (and look themselves up with
:func:`otshare.experiments.named.pick`, so every miss reads ``unknown suite 'x'; choose one of
a, b, c``); this module only finds them by kind, and nothing in the experiments imports it.
:func:`train_defaults` is what the command line asks for the defaults of ``--preset`` and
``--suite``. The tables are read on first use (their modules import JAX and the agents).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from otshare.experiments.named import pick

if TYPE_CHECKING:
    from otshare.agents.settings import LearnerSetting
    from otshare.config import TrainConfig
    from otshare.experiments.suites import Suite

__all__ = ["KINDS", "Kind", "learner", "lookup", "names", "preset", "suite", "train_defaults"]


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
    from otshare.experiments.reproduce import SIZES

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


def _kind(kind: str) -> Kind:
    if kind not in KINDS:
        raise KeyError(f"no kind of named configuration {kind!r}; one of {', '.join(KINDS)}")
    return KINDS[kind]


def names(kind: str) -> tuple[str, ...]:
    """The names of ``kind``, in the order its table lists them."""
    return tuple(_kind(kind).table())


def lookup(kind: str, name: str) -> Any:
    """The configuration of ``kind`` called ``name``; ``ValueError``
    (:func:`~otshare.experiments.named.unknown`) if there is none."""
    return pick(kind, _kind(kind).table(), name)


def preset(name: str) -> TrainConfig:
    """The preset called ``name``."""
    return lookup("preset", name)


def suite(name: str) -> Suite:
    """The suite called ``name``."""
    return lookup("suite", name)


def learner(name: str) -> LearnerSetting:
    """The learner setting called ``name`` (a learner and its hyper-parameters)."""
    return lookup("learner setting", name)


def train_defaults(kind: str, name: str) -> TrainConfig:
    """The :class:`~otshare.config.TrainConfig` a ``preset`` or a ``suite`` gives as defaults
    (a suite's: :meth:`~otshare.experiments.suites.Suite.train_config`)."""
    if kind == "preset":
        return preset(name)
    if kind == "suite":
        return suite(name).train_config()
    raise KeyError(f"a {kind} gives no train defaults; only a preset or a suite does")
