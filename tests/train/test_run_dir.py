"""The run folder: the one definition of finished, a run's end as one step that resume completes,
no half-written checkpoint, buffers checked against the machine's memory."""

import dataclasses

import numpy as np
import pytest

from otshare.config import TrainConfig
from otshare.agents.config import SACConfig
from otshare.train import resume, train
from otshare.train import run_dir
from otshare.train.buffer import buffer_bytes, init_buffers
from otshare.train.run_dir import RunPaths, is_finished, read_rows, run_status

TINY = TrainConfig(tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"), total_steps=200,
                   eval_every=50, eval_episodes=1,
                   sac=SACConfig(buffer_size=100, batch_size=8, learning_starts=20))


@pytest.mark.slow
def test_a_run_killed_before_its_end_is_unfinished_and_resume_finishes_it(tmp_path, monkeypatch):
    from otshare.train import loop

    out = tmp_path / "run"

    def killed(*args, **kwargs):  # the process dies after the last checkpoint, before the figure
        raise KeyboardInterrupt

    monkeypatch.setattr(loop, "finish", killed)
    with pytest.raises(KeyboardInterrupt):
        train(TINY, out, progress=False)
    paths = RunPaths(out)
    status = run_status(out)
    assert status.agent_step == status.total == TINY.agent_steps  # every row is there ...
    assert not status.finished and not is_finished(out)  # ... but the run did not end
    assert not paths.curve.exists() and not paths.done.exists()
    rows = read_rows(paths.metrics)
    monkeypatch.undo()
    resume(out, progress=False)
    assert is_finished(out) and paths.curve.is_file()
    assert run_dir.read_done(out)["wall_time_s"] > 0  # the finishing invocation's time
    assert read_rows(paths.metrics) == rows  # nothing trained again, nothing lost
    with pytest.raises(FileExistsError, match="already holds a finished run"):
        train(TINY, out, progress=False)


def test_mark_finished_keeps_the_first_time_and_adds_fields(tmp_path):
    paths = RunPaths(tmp_path)
    assert not is_finished(tmp_path) and run_dir.read_done(tmp_path) == {}
    run_dir.mark_finished(paths)
    first = run_dir.read_done(tmp_path)["finished"]
    run_dir.mark_finished(paths, name="x", wall_time_s=1.5)
    done = run_dir.read_done(tmp_path)
    assert is_finished(tmp_path) and done == {"finished": first, "name": "x", "wall_time_s": 1.5}


def test_a_failed_checkpoint_write_leaves_the_old_one_and_no_temporary_file(tmp_path,
                                                                          monkeypatch):
    path = RunPaths(tmp_path).checkpoint
    run_dir.write_atomic(path, b"step 1")

    def full_disk(fd):  # the bytes went to the temporary file; making them durable fails
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(run_dir.os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space left"):
        run_dir.write_atomic(path, b"step 2")
    monkeypatch.undo()
    assert not path.with_suffix(".tmp").exists()
    assert path.read_bytes() == b"step 1"


def test_buffer_bytes_counts_every_field():
    buffers = init_buffers(3, 50, (7, 7, 3), np.uint8, info_width=2)
    held = sum(np.asarray(f).nbytes for f in buffers.data)
    assert buffer_bytes(3, 50, (7, 7, 3), np.uint8, info_width=2) == held


def test_buffers_larger_than_the_machine_are_refused_before_allocating(monkeypatch):
    from otshare.train import buffer

    monkeypatch.setattr(buffer, "machine_memory", lambda: 10 * 2**30)
    need = buffer_bytes(2, 10**9, (7, 7, 3), np.uint8)
    assert need > 10 * 2**30
    with pytest.raises(ValueError, match=r"would need .* GiB, more than this machine's 10.0 GiB; "
                                         r"lower the buffer size"):
        init_buffers(2, 10**9, (7, 7, 3), np.uint8)
    init_buffers(2, 1000, (7, 7, 3), np.uint8)  # a small one is fine


def test_the_trainer_refuses_a_buffer_the_machine_cannot_hold_and_writes_nothing(tmp_path):
    config = dataclasses.replace(TINY, sac=dataclasses.replace(TINY.sac, buffer_size=10**12))
    with pytest.raises(ValueError, match="more than this machine's"):
        train(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
