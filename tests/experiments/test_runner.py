"""The runner on tiny configs: local processes and Ray, skipping, continuing, isolation."""

import dataclasses
import json

import pytest

from otshare.agents.sac import SACConfig
from otshare.config import TrainConfig
from otshare.experiments.runner import DONE_FILE, LOG_FILE, RunSpec, run_all

TINY = TrainConfig(
    tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"),
    total_steps=160, eval_every=40, eval_episodes=1,
    sac=SACConfig(buffer_size=200, batch_size=16, learning_starts=20),
)


def _spec(tmp_path, name, **changes):
    return RunSpec(name, dataclasses.replace(TINY, **changes), tmp_path / name)


def _metric_rows(run_dir):
    return (run_dir / "metrics.csv").read_text().strip().splitlines()


@pytest.mark.slow
def test_local_backend_runs_skips_and_isolates_a_failure(tmp_path):
    good = _spec(tmp_path, "good", sharing="ot", seed=1)
    bad = _spec(tmp_path, "bad", tasks=("OTShare/NoSuchRoom-v0",))
    outcomes = run_all([good, bad], backend="local", workers=2, progress=False)
    assert [o.status for o in outcomes] == ["done", "failed"]
    # the good run finished and holds its marker and its log
    done = json.loads((good.run_dir / DONE_FILE).read_text())
    assert done["wall_time_s"] > 0
    assert len(_metric_rows(good.run_dir)) == 1 + 2 * 2  # header + 2 evals x 2 tasks
    assert (good.run_dir / LOG_FILE).is_file()
    # the failure names the cause and points to a log holding the traceback
    fail = outcomes[1]
    assert "unknown task id" in fail.error and fail.log == bad.run_dir / LOG_FILE
    assert "Traceback" in fail.log.read_text()
    assert not (bad.run_dir / DONE_FILE).exists()

    # again: the finished run is skipped (not retrained), the failed one is tried again
    before = (good.run_dir / "metrics.csv").stat().st_mtime_ns
    again = run_all([good, bad], backend="local", workers=1, progress=False)
    assert [o.status for o in again] == ["skipped", "failed"]
    assert again[0].wall_time_s == pytest.approx(done["wall_time_s"])
    assert (good.run_dir / "metrics.csv").stat().st_mtime_ns == before


@pytest.mark.slow
def test_unfinished_run_is_continued_not_restarted(tmp_path):
    spec = _spec(tmp_path, "run", sharing="none")
    assert run_all([spec], workers=1, progress=False)[0].status == "done"
    rows = _metric_rows(spec.run_dir)
    (spec.run_dir / DONE_FILE).unlink()  # as if killed after its last checkpoint
    out = run_all([spec], workers=1, progress=False)[0]
    assert out.status == "done" and out.resumed
    assert _metric_rows(spec.run_dir) == rows
    assert (spec.run_dir / DONE_FILE).is_file()


@pytest.mark.slow
def test_a_different_config_in_the_run_dir_is_an_error(tmp_path):
    spec = _spec(tmp_path, "run", sharing="none")
    run_all([spec], workers=1, progress=False)
    (spec.run_dir / DONE_FILE).unlink()
    other = dataclasses.replace(spec, config=dataclasses.replace(spec.config, seed=5))
    out = run_all([other], workers=1, progress=False)[0]
    assert out.status == "failed" and "different config" in out.error


def test_argument_errors(tmp_path):
    spec = _spec(tmp_path, "run")
    with pytest.raises(ValueError, match="backend"):
        run_all([spec], backend="slurm")
    with pytest.raises(ValueError, match="share the run directory"):
        run_all([spec, dataclasses.replace(spec, name="again")])
    with pytest.raises(ValueError, match="address is for the ray backend"):
        run_all([spec], address="auto")


@pytest.mark.slow
def test_ray_backend(tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install ray)")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        good = _spec(tmp_path, "good", sharing="full")
        bad = _spec(tmp_path, "bad", tasks=("OTShare/NoSuchRoom-v0",))
        outcomes = run_all([good, bad], backend="ray", progress=False)
        assert [o.status for o in outcomes] == ["done", "failed"]
        assert "unknown task id" in outcomes[1].error
        assert len(_metric_rows(good.run_dir)) == 5
        assert run_all([good], backend="ray", progress=False)[0].status == "skipped"
    finally:
        ray.shutdown()


def test_local_workers_are_pinned_one_cpu_each():
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    from otshare.experiments import runner

    assert runner._worker_cpus(1) is None  # a single worker keeps every core
    assert runner._worker_cpus(10_000) is None  # more workers than CPUs: no pinning
    cpus = runner._worker_cpus(2)
    if cpus is None:
        pytest.skip("needs 2 CPUs")
    assert len(set(cpus)) == 2 and set(cpus) <= os.sched_getaffinity(0)
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    for c in cpus:
        queue.put(c)
    with ProcessPoolExecutor(2, mp_context=ctx, initializer=runner._init_worker,
                             initargs=({}, queue)) as pool:
        seen = [pool.submit(os.sched_getaffinity, 0).result() for _ in range(4)]
    assert all(len(s) == 1 and s <= set(cpus) for s in seen)
