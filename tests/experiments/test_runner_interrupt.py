"""Ctrl-C on a sweep stops its workers at once; the next invocation resumes their runs."""

import contextlib
import os
import signal
import subprocess
import sys
import time

import pytest

SCRIPT = """
import sys
from pathlib import Path
from otshare.agents.config import SACConfig
from otshare.config import TrainConfig
from otshare.experiments.runner import RunSpec, run_all

out = Path(sys.argv[1])
cfg = TrainConfig(tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"), total_steps=400_000,
                  eval_every=50, eval_episodes=1, engine="python",
                  sac=SACConfig(buffer_size=1000, batch_size=16, learning_starts=20))
run_all([RunSpec(f"r{i}", cfg, out / f"r{i}") for i in range(4)], workers=2, progress=False)
"""


def _sweep_with_two_training_workers(tmp_path):
    """Start the sweep of :data:`SCRIPT` in its own process group and wait until both workers
    write metrics; ``(process, the two metrics files)``."""
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(tmp_path)],
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    metrics = [tmp_path / f"r{i}" / "metrics.csv" for i in range(2)]
    deadline = time.time() + 300  # starting two JAX workers takes minutes on a loaded machine
    while not all(m.exists() for m in metrics) and time.time() < deadline:
        time.sleep(0.2)  # both workers are training
    if not all(m.exists() for m in metrics):
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        pytest.fail("the workers wrote no metrics within 300 s")
    return proc, metrics


@pytest.mark.slow
def test_ctrl_c_stops_the_workers_at_once(tmp_path):
    # a terminal's Ctrl-C signals the whole process group: the sweep and its workers. With more
    # runs than workers, a worker whose run was interrupted takes the next queued run (the pool
    # catches the worker's KeyboardInterrupt), and the sweep used to wait for it
    proc, metrics = _sweep_with_two_training_workers(tmp_path)
    try:
        t0 = time.perf_counter()
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=30)
        stopped = time.perf_counter() - t0
    finally:  # a failed check must not leave the sweep and its workers training (400k steps)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    sizes = [m.stat().st_size for m in metrics]
    time.sleep(2)
    assert [m.stat().st_size for m in metrics] == sizes  # no worker still writing
    assert stopped < 10, f"the sweep took {stopped:.1f} s to stop"
    assert not any((tmp_path / f"r{i}" / "done.json").exists() for i in range(4))
    assert not any((tmp_path / f"r{i}" / "metrics.csv").exists() for i in (2, 3))


@pytest.mark.slow
def test_sigterm_to_the_sweep_alone_stops_its_workers(tmp_path):
    # `kill PID` signals the sweep only, not its workers. Left at its default, SIGTERM ended the
    # sweep and its workers went on training, orphaned, in the run folders a next invocation
    # resumes (seen 2026-12-18: two orphans finished three more runs of a stopped comparison)
    proc, metrics = _sweep_with_two_training_workers(tmp_path)
    try:
        proc.send_signal(signal.SIGTERM)  # the sweep's own process, not its group
        proc.wait(timeout=30)
        sizes = [m.stat().st_size for m in metrics]
        time.sleep(3)
        assert [m.stat().st_size for m in metrics] == sizes  # no worker still writing
    finally:  # the group holds the workers even if the sweep is gone
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not any((tmp_path / f"r{i}" / "done.json").exists() for i in range(4))
