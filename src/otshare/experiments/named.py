"""The one wording of a name that does not exist, for every kind of named configuration.

A leaf module: the tables (presets, suites, experiments) use it for their own look-ups, and
:mod:`otshare.experiments.registry`, which finds every table by kind, uses it too, so that each
look-up fails with the same message: ``unknown suite 'x'; choose one of a, b, c``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TypeVar

from otshare.errors import UserError

__all__ = ["pick", "unknown"]

T = TypeVar("T")


def unknown(kind: str, name: str, choices: Iterable[str]) -> UserError:
    """The error for ``name``, which is none of the ``choices`` of ``kind``.

    >>> str(unknown("suite", "x", ("a", "b")))
    "unknown suite 'x'; choose one of a, b"
    """
    return UserError(f"unknown {kind} {name!r}; choose one of {', '.join(choices)}")


def pick(kind: str, table: Mapping[str, T], name: str) -> T:
    """``table[name]``, or the :func:`unknown` error (choices in the table's order)."""
    if name not in table:
        raise unknown(kind, name, table)
    return table[name]
