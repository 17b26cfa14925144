"""Ctrl-C (and the runner's SIGTERM) as ``KeyboardInterrupt``, never swallowed.

Python raises ``KeyboardInterrupt`` wherever the main thread is when the signal arrives. When
that is inside a garbage-collection callback, the exception is printed as "Exception ignored
in ..." and dropped, and the program goes on as if nothing had been pressed. JAX registers such
a callback (``jax._src.lib._xla_gc_callback``, run at the start and end of every collection),
and during start-up, while modules are imported, the collector runs often: one Ctrl-C in the
first seconds of ``otshare train`` was lost in about half the tries. And an exception raised
while JAX is imported can crash the process: its C++ extension (``jaxlib._jax``, nanobind)
runs Python code while it initialises and does not survive an exception there. A Ctrl-C about
0.3 s into ``otshare train`` ended in a segmentation fault (exit 139) or an abort
("terminate called after throwing an instance of 'nanobind::python_error'") in about one try
of six. So the handler raises only outside both; inside one it sends the signal again a moment
later, from a timer thread, when the callback has returned or JAX is imported.

Imports nothing of otshare, so the console script can install it before anything else loads.
"""

from __future__ import annotations

import gc
import os
import signal
import threading
from types import FrameType

__all__ = ["FRAGILE_IMPORTS", "RETRY_S", "install", "interrupt", "unsafe_to_raise"]

RETRY_S = 0.02
"""Seconds after which a signal that arrived inside a collection callback is sent again."""


FRAGILE_IMPORTS = ("jax", "jaxlib")
"""Packages whose import must not be interrupted (module docstring)."""


def unsafe_to_raise(frame: FrameType | None) -> bool:
    """Whether ``frame`` or a frame it was called from runs one of ``gc.callbacks`` or a
    finaliser ``__del__`` (where an exception is dropped), creates an extension module, or runs the module body of a package of
    :data:`FRAGILE_IMPORTS` (where an exception may crash the process)."""
    codes = {getattr(cb, "__code__", None) for cb in gc.callbacks} - {None}
    while frame is not None:
        code = frame.f_code
        if code in codes or code.co_name == "__del__" or (
                code.co_name == "create_module" and code.co_filename.startswith("<frozen importlib")):
            return True
        if code.co_name == "<module>" and str(frame.f_globals.get(
                "__name__", "")).partition(".")[0] in FRAGILE_IMPORTS:
            return True
        frame = frame.f_back
    return False


def interrupt(signum: int, frame: FrameType | None) -> None:
    """A signal handler: ``KeyboardInterrupt`` now, or the same signal again in
    :data:`RETRY_S` where raising is unsafe (:func:`unsafe_to_raise`; module docstring)."""
    if unsafe_to_raise(frame):
        threading.Timer(RETRY_S, os.kill, (os.getpid(), signum)).start()
        return
    raise KeyboardInterrupt(f"signal {signum}")


def install() -> None:
    """Handle SIGINT with :func:`interrupt` (the main thread only; elsewhere nothing changes,
    and a SIGINT that the parent process set to be ignored stays ignored)."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        return
    signal.signal(signal.SIGINT, interrupt)
