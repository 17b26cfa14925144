"""Ctrl-C is never lost and never lands where it can crash the process (otshare.interrupt)."""

import gc
import inspect
import os
import signal
import time

import pytest

from otshare import interrupt


def test_frames_where_raising_is_unsafe():
    seen = {}

    def callback(phase, info):
        seen.setdefault("gc", interrupt.unsafe_to_raise(inspect.currentframe()))

    class Finalised:
        def __del__(self):
            seen["del"] = interrupt.unsafe_to_raise(inspect.currentframe())

    gc.callbacks.append(callback)
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(callback)
    Finalised()  # no reference left: __del__ runs now
    assert seen == {"gc": True, "del": True}
    assert not interrupt.unsafe_to_raise(inspect.currentframe())


def test_a_ctrl_c_inside_a_gc_callback_arrives_when_it_returns():
    """Python drops an exception raised in a gc callback ("Exception ignored"); JAX has one, so a
    plain handler loses a Ctrl-C that lands there. This one sends it again afterwards."""
    previous = signal.getsignal(signal.SIGINT)
    interrupt.install()
    fired = []

    def callback(phase, info):
        if not fired:
            fired.append(True)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the signal is handled here, inside the callback

    gc.callbacks.append(callback)
    try:
        with pytest.raises(KeyboardInterrupt):
            gc.collect()
            time.sleep(2)  # the interrupt arrives well before this ends
    finally:
        gc.callbacks.remove(callback)
        signal.signal(signal.SIGINT, previous)
    assert fired


SCRIPT = """
import os, signal, sys, threading, time
if sys.argv[1] == "otshare":
    from otshare.interrupt import install
    install()
def fire():  # a Ctrl-C as soon as JAX's import has begun
    while "jaxlib" not in sys.modules:
        time.sleep(0.0005)
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=fire, daemon=True).start()
try:
    import jax
    time.sleep(5)
    print("lost")
except KeyboardInterrupt:
    print("interrupted; jax imported:", hasattr(sys.modules.get("jax"), "jit"))
"""


@pytest.mark.parametrize("handler, imported", [("otshare", True), ("python", False)])
def test_a_ctrl_c_during_jaxs_import_waits_for_its_end(handler, imported, otshare):
    """An exception inside JAX's import can crash the process (its C++ extension runs Python
    code while it initialises: a segmentation fault or an abort at about one Ctrl-C in six,
    0.3 s into `otshare train`). Python's own handler raises there (the second case, which
    shows that the signal does land inside the import); otshare's waits until JAX is in.
    Under Python's handler an interrupt inside the import is sometimes lost altogether (seen on
    a cold disk cache: the script prints "lost"), so that case, the control, is tried up to
    three times for one interrupt that lands inside the import; otshare's must hold every time.
    """
    tries = 1 if handler == "otshare" else 3
    for _ in range(tries):
        proc = otshare.python("-c", SCRIPT, handler, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        if proc.stdout.strip() != "lost":
            break
    assert proc.stdout.strip() == f"interrupted; jax imported: {imported}"


def test_the_console_script_ends_a_ctrl_c_in_its_imports_in_one_line(otshare):
    """A Ctrl-C while the command line itself is imported: the same one line and status 130."""
    code = ("import os, signal, sys, threading, time\n"
            "sys.argv = ['otshare', '--help']\n"
            "import otshare.interrupt as i; i.install()\n"
            "import builtins; real = builtins.__import__\n"
            "def slow(name, *a, **k):\n"
            "    if name == 'tyro':\n"
            "        os.kill(os.getpid(), signal.SIGINT); time.sleep(0.2)\n"
            "    return real(name, *a, **k)\n"
            "builtins.__import__ = slow\n"
            "from otshare.entry import main\n"
            "sys.exit(main())\n")
    proc = otshare.python("-c", code)
    assert proc.returncode == 130, (proc.returncode, proc.stderr[-2000:])
    assert proc.stderr.strip() == "otshare: interrupted" and "Traceback" not in proc.stderr
