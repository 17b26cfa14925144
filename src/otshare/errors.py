"""The error of a user's mistake, told apart from a bug.

Every check of otshare's that refuses a value, a file or a combination raises
:class:`UserError`, whose message names what is wrong and how to fix it. It is a
``ValueError``, so code that catches ``ValueError`` (and the library's documented contracts:
"``ValueError`` naming the argument") keeps working. The command line prints a ``UserError``
(and an ``OSError``: a missing or unreadable file) as one line; any other exception is a bug,
a ``ValueError`` raised inside NumPy, JAX or a task's own code among them, and gets its
traceback.

Imports nothing of otshare, so every layer may use it.
"""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(ValueError):
    """A value, file or combination that otshare refuses; the message says what to change."""
