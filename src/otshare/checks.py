"""When configuration dataclasses check their values: at construction, except while the command
line is being parsed.

Every configuration dataclass (``TrainConfig``, ``SACConfig``, ``OTConfig``, ...) checks its
values in ``__post_init__`` and raises ``ValueError`` naming the field. tyro builds the nested
dataclasses one by one while it parses, and reports a nested one's ``ValueError`` under its own
internal path ("Error parsing __tyro-dummy-inner__.config.sac: ..."). So the command line parses
with the checks deferred (:func:`deferred`) and then checks the whole parsed configuration once
(:func:`checked`), and a bad value becomes the same one-line ``otshare: error:`` as any other.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
from typing import Any

__all__ = ["active", "checked", "deferred", "unchecked"]

_ACTIVE: contextvars.ContextVar[bool] = contextvars.ContextVar("otshare_checks", default=True)


def active() -> bool:
    """Whether ``__post_init__`` checks run now (False only inside :func:`deferred`)."""
    return _ACTIVE.get()


@contextlib.contextmanager
def deferred():
    """Construct configuration dataclasses without their checks (for the parser)."""
    token = _ACTIVE.set(False)
    try:
        yield
    finally:
        _ACTIVE.reset(token)


def checked(obj: Any) -> Any:
    """``obj`` rebuilt with every configuration dataclass in it checked (innermost first);
    ``ValueError`` as the dataclasses raise it. Other values are returned as they are."""
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        return obj
    fields = {f.name: checked(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    return dataclasses.replace(obj, **fields)


def unchecked(cls, **kwargs):
    """``cls(**kwargs)`` without its checks: a record of a run that is not trained here (the fake
    runs of the report tests, whose budgets are too small to train)."""
    with deferred():
        return cls(**kwargs)
