"""Run many training runs in parallel: local worker processes (default) or a Ray cluster.

Each run is a :class:`RunSpec` (a name, a :class:`~otshare.config.TrainConfig` and its run
directory) executed by :func:`otshare.train.train` in a process of its own. A sweep can be stopped
and started again:

* a run whose ``done.json`` holds the runner's own fields (written after ``train`` returned and
  the post steps ran: :func:`is_finished`) is *skipped*;
* a run whose directory holds a started run (``config.json`` and a checkpoint or metrics) is
  *continued* with :func:`otshare.train.resume`;
* anything else is trained from the start.

Runs on the fused path (:mod:`otshare.train.fused`) that differ only in their seed are one
*job*: their seeds train as one program in one process (:func:`run_group`,
:func:`otshare.train.loop.train_seeds`), each into its own folder; every other run is a job of
its own (:func:`run_one`).

A run that raises is reported as *failed* with its log (each run's stdout and stderr go to
``RUN_DIR/log.txt``) and the other runs go on.

With several workers on a small machine every worker is limited to one thread (XLA's CPU
thread pool, OpenMP, OpenBLAS), so that ``workers`` processes use ``workers`` cores and do not
fight over them. The variables are set in the environment the worker process starts with, before
it imports NumPy or JAX.

This module imports neither JAX nor the trainer at import time: the spawned workers import them
after their environment is set.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import os
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from otshare.errors import UserError
from otshare.train.run_dir import RunPaths, read_done, read_run_config

if TYPE_CHECKING:  # the real import happens in the worker, after its thread settings
    from otshare.config import TrainConfig

__all__ = [
    "DONE_FILE",
    "LOG_FILE",
    "RunOutcome",
    "RunSpec",
    "SINGLE_THREAD_ENV",
    "SINGLE_THREAD_XLA",
    "is_finished",
    "jobs_of",
    "run_all",
    "run_group",
    "run_one",
]

DONE_FILE = RunPaths(Path()).done.name
"""The run folder's ``done.json`` (:mod:`otshare.train.run_dir`): the trainer writes it when a run
ends; the runner adds its fields (name, wall time, post steps) once the post steps are done."""
LOG_FILE = RunPaths(Path()).log.name
"""Each run's stdout and stderr."""

# XLA's CPU thread pool does not speed up these small networks, and its idle threads spin
# against the host's NumPy work (the sharing distances) on the same cores: with one XLA thread a
# 2-task ot round took 7.7 ms instead of 10.2 ms (benchmarks/NOTES.md).
SINGLE_THREAD_XLA = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
"""``XLA_FLAGS`` for one XLA CPU thread: every worker's, and the ``otshare`` command's own unless
the user set ``XLA_FLAGS``."""

SINGLE_THREAD_ENV: dict[str, str] = {
    "XLA_FLAGS": SINGLE_THREAD_XLA,
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
"""Environment of a worker when several run side by side: one thread each."""

Status = Literal["done", "skipped", "failed"]


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training run of a sweep.

    Attributes
    ----------
    name : str
        Shown in progress and outcomes (e.g. ``quick-left-right-ot-s0``).
    config : TrainConfig
        What to train.
    run_dir : Path
        Its run directory (``train``'s ``out``).
    post : tuple of str
        ``"module:function"`` callables run in the worker after training, each as
        ``function(run_dir)``, before ``done.json`` is written (e.g. state-visitation rollouts);
        their work is therefore skipped together with the run once it is done.
    """

    name: str
    config: TrainConfig
    run_dir: Path
    post: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class RunOutcome:
    """What happened to one run.

    ``status``: ``done`` (trained or continued now), ``skipped`` (already finished before) or
    ``failed`` (``error`` holds the exception's last line; ``log`` the full log).
    ``wall_time_s`` is this execution's time (for ``skipped``: the time recorded in ``done.json``).
    """

    name: str
    run_dir: Path
    status: Status
    wall_time_s: float
    log: Path
    error: str | None = None
    resumed: bool = False


def is_finished(run_dir: Path) -> bool:
    """Whether the sweep is done with ``run_dir``: the run is finished
    (:func:`otshare.train.run_dir.is_finished`) and the runner recorded its post steps there.
    A run the trainer finished whose post steps never ran is continued (``resume`` has nothing
    left to train; the post steps then run)."""
    return "name" in read_done(run_dir)  # {} when there is no done.json


# --------------------------------------------------------------------------- the worker side
@contextlib.contextmanager
def _redirect_output(log: Path):
    """Send Python's and the C level's stdout/stderr to ``log`` (appending) for the block."""
    log.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    with log.open("a", buffering=1) as fh:
        saved_fds = (os.dup(1), os.dup(2))
        saved = (sys.stdout, sys.stderr)
        try:
            os.dup2(fh.fileno(), 1)
            os.dup2(fh.fileno(), 2)
            sys.stdout = sys.stderr = fh
            yield fh
        finally:
            fh.flush()
            sys.stdout, sys.stderr = saved
            os.dup2(saved_fds[0], 1)
            os.dup2(saved_fds[1], 2)
            os.close(saved_fds[0])
            os.close(saved_fds[1])


def _call(target: str, run_dir: Path) -> None:
    module, _, func = target.partition(":")
    if not func:
        raise UserError(f"post step {target!r} is not 'module:function'")
    getattr(importlib.import_module(module), func)(run_dir)


def _logged_failure(err: BaseException, log: Path) -> str:
    """The traceback of a run's failure appended to its ``log``; the error's first line.
    Ctrl-C is raised again (the sweep stops)."""
    if isinstance(err, KeyboardInterrupt):
        raise err
    try:
        with log.open("a") as fh:
            fh.write(traceback.format_exc())
    except OSError:
        pass
    return f"{type(err).__name__}: {err}".splitlines()[0]


def check_folder(root: Path, config) -> None:
    """``UserError`` if the started run in ``root`` has another config than ``config`` (the
    saved config read as this version reads it: a field added since, with its default, is no
    difference)."""
    from otshare.config import config_json

    if config_json(read_run_config(RunPaths(root))) != config_json(config):
        raise UserError(f"{root} holds a run with a different config; remove it or choose "
                        "another output directory")


def run_one(name: str, config: dict, run_dir: str, post: Sequence[str] = (),
            env: dict[str, str] | None = None) -> dict:
    """Execute one run in this process; never raises (a failure is returned as such).

    Takes and returns plain data (the config as :func:`otshare.config.config_to_dict`) so that it
    can be shipped to a worker process or a Ray task without importing JAX first.
    """
    for k, v in (env or {}).items():
        os.environ[k] = v  # XLA reads its flags when its backend starts, after this
    root = Path(run_dir)
    log = root / LOG_FILE
    if is_finished(root):
        done = read_done(root)
        return {"name": name, "run_dir": run_dir, "status": "skipped",
                "wall_time_s": float(done.get("wall_time_s", 0.0)), "log": str(log)}
    t0 = time.perf_counter()
    resumed = False
    try:
        with _redirect_output(log):
            print(f"=== {name}: started {time.strftime('%Y-%m-%d %H:%M:%S')} pid {os.getpid()}",
                  flush=True)
            from otshare.config import config_from_dict
            from otshare.train.loop import resume, train
            from otshare.train.run_dir import mark_finished

            cfg = config_from_dict(config)
            paths = RunPaths(root)
            if paths.started():
                check_folder(root, cfg)
                resumed = True
                print("continuing from the last checkpoint", flush=True)
                resume(root, progress=True)
            else:
                train(cfg, root, progress=True)
            for target in post:
                _call(target, root)
            wall = time.perf_counter() - t0
            mark_finished(paths, name=name, wall_time_s=wall, resumed=resumed,
                          post=list(post))
            print(f"=== {name}: done in {wall:.1f} s", flush=True)
        return {"name": name, "run_dir": run_dir, "status": "done", "wall_time_s": wall,
                "log": str(log), "resumed": resumed}
    except BaseException as err:  # noqa: BLE001 - a run's failure must not stop the sweep
        return {"name": name, "run_dir": run_dir, "status": "failed",
                "wall_time_s": time.perf_counter() - t0, "log": str(log),
                "error": _logged_failure(err, log), "resumed": resumed}


def run_group(payloads: Sequence[tuple], env: dict[str, str] | None = None) -> list[dict]:
    """Execute one job: a run alone (:func:`run_one`), or runs that differ only in their seed
    as one program (:func:`otshare.train.loop.train_seeds`; its log is the first run's, the
    others' logs point there). Never raises; one outcome per run, in order."""
    for k, v in (env or {}).items():
        os.environ[k] = v
    if len(payloads) == 1 or not _together(payloads):
        return [run_one(*p, env) for p in payloads]
    roots = [Path(p[2]) for p in payloads]
    log = roots[0] / LOG_FILE
    names = [p[0] for p in payloads]
    t0 = time.perf_counter()
    try:
        with _redirect_output(log):
            print(f"=== {', '.join(names)}: started {time.strftime('%Y-%m-%d %H:%M:%S')} pid "
                  f"{os.getpid()}, as one program", flush=True)
            from otshare.config import config_from_dict
            from otshare.train.loop import train_seeds
            from otshare.train.run_dir import mark_finished

            configs = [config_from_dict(p[1]) for p in payloads]
            for root in roots[1:]:
                root.mkdir(parents=True, exist_ok=True)
                with (root / LOG_FILE).open("a") as fh:
                    fh.write(f"trained in one program with {', '.join(names)}; log: {log}\n")
            resumed = [RunPaths(r).started() for r in roots]
            train_seeds(configs, roots, progress=True)
            wall = (time.perf_counter() - t0) / len(payloads)
            for p, root, again in zip(payloads, roots, resumed):
                for target in p[3]:
                    _call(target, root)
                mark_finished(RunPaths(root), name=p[0], wall_time_s=wall, resumed=again,
                              post=list(p[3]), together=names)
            print(f"=== {', '.join(names)}: done in {wall * len(payloads):.1f} s", flush=True)
        return [{"name": p[0], "run_dir": p[2], "status": "done", "wall_time_s": wall,
                 "log": str(log), "resumed": again} for p, again in zip(payloads, resumed)]
    except BaseException as err:  # noqa: BLE001 - a job's failure must not stop the sweep
        last = _logged_failure(err, log)
        return [{"name": p[0], "run_dir": p[2], "status": "failed",
                 "wall_time_s": time.perf_counter() - t0, "log": str(log), "error": last}
                for p in payloads]


def _together(payloads: Sequence[tuple]) -> bool:
    """Whether a job's runs can train as one program: none finished, every started one with
    its own config and all at the same step (else each runs alone, :func:`run_one`, which
    skips, refuses or continues it as it would any run)."""
    from otshare.config import config_from_dict
    from otshare.train.run_dir import run_status

    steps = set()
    for _, config, run_dir, _ in payloads:
        root = Path(run_dir)
        if is_finished(root):
            return False
        if RunPaths(root).started():
            try:
                check_folder(root, config_from_dict(config))
                steps.add(run_status(root).agent_step)
            except (UserError, OSError, ValueError):
                return False
        else:
            steps.add(0)
    return len(steps) == 1


def jobs_of(specs: Sequence[RunSpec], workers: int = 1) -> list[list[int]]:
    """The sweep's jobs, as indices into ``specs``: the runs on the fused path that differ only
    in their seed (and have the same post steps) together, in the order of their first run;
    every other run alone. While there are fewer jobs than ``workers``, the largest job is
    split in two, so that every worker has one."""
    from otshare.train.fused.choice import uses_fused

    groups: dict[Any, list[int]] = {}
    for i, spec in enumerate(specs):
        key: Any = i
        if uses_fused(spec.config):
            key = (repr(dataclasses.replace(spec.config, seed=0)), spec.post)
        groups.setdefault(key, []).append(i)
    jobs = list(groups.values())
    while len(jobs) < workers and max(len(j) for j in jobs) > 1:
        largest = max(jobs, key=len)
        half = len(largest) // 2
        jobs[jobs.index(largest):jobs.index(largest) + 1] = [largest[:half], largest[half:]]
    return jobs


def _init_worker(env: dict[str, str], cpus=None) -> None:
    os.environ.update(env)
    if cpus is not None:  # before JAX starts: XLA sizes its CPU thread pool from the affinity
        import queue

        try:
            os.sched_setaffinity(0, {cpus.get(timeout=10)})
        except (queue.Empty, OSError):  # more workers than CPUs handed out, or not allowed
            pass


def _worker_cpus(n: int) -> list[int] | None:
    """One CPU per worker when ``n`` workers fit on this process's CPUs, else None (no pinning).

    XLA's CPU client starts one pool thread per CPU it may use, whatever ``XLA_FLAGS`` says, and
    those threads run parts of every jitted call; two workers on two cores were then four busy
    threads. Pinned, each worker's XLA pool has one thread on its own core: two concurrent
    2-task ``otshare train`` runs took 21.0-21.4 s instead of 22.9 s (benchmarks/NOTES.md).
    """
    if n < 2 or not hasattr(os, "sched_setaffinity"):
        return None
    mine = sorted(os.sched_getaffinity(0))
    return mine[:n] if n <= len(mine) else None


# --------------------------------------------------------------------------- the driver side
@contextlib.contextmanager
def environment(env: dict[str, str]):
    """Temporarily set ``env`` in this process (inherited by the processes started meanwhile),
    then restore each variable as it was."""
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.enabled = enabled
        self.total = total
        self._p = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            self._p = Progress(TextColumn("[bold]runs[/]"), BarColumn(), MofNCompleteColumn(),
                               TimeElapsedColumn(), TextColumn("{task.fields[last]}"),
                               console=Console(stderr=True))
            self._p.__enter__()
            self._task = self._p.add_task("runs", total=self.total, last="")
        return self

    def advance(self, outcome: RunOutcome) -> None:
        if not self.enabled:
            return
        colour = {"done": "green", "skipped": "cyan", "failed": "red"}[outcome.status]
        extra = f" ({outcome.error}; log: {outcome.log})" if outcome.error else ""
        self._p.console.print(
            f"[{colour}]{outcome.status}[/] {outcome.name} {outcome.wall_time_s:.0f} s{extra}",
            highlight=False)
        self._p.update(self._task, advance=1, last=outcome.name)

    def __exit__(self, *exc):
        if self._p is not None:
            self._p.__exit__(*exc)
        return False


def _outcome(d: dict) -> RunOutcome:
    return RunOutcome(name=d["name"], run_dir=Path(d["run_dir"]), status=d["status"],
                      wall_time_s=float(d["wall_time_s"]), log=Path(d["log"]),
                      error=d.get("error"), resumed=bool(d.get("resumed", False)))


def _payload(spec: RunSpec) -> tuple:
    from otshare.config import config_to_dict

    return (spec.name, config_to_dict(spec.config), str(Path(spec.run_dir).resolve()),
            tuple(spec.post))


def run_all(
    specs: Sequence[RunSpec],
    backend: Literal["local", "ray"] = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
) -> list[RunOutcome]:
    """Execute every run of ``specs``, each in its own process; return their outcomes in order.

    Parameters
    ----------
    specs : sequence of RunSpec
        Run directories must be distinct.
    backend : {"local", "ray"}
        ``local``: a process pool (spawn start method: JAX is not fork-safe) on this machine.
        ``ray``: one Ray task per run (``num_cpus=1``), on the cluster at ``address`` or on a local
        Ray instance started here if ``address`` is None (``pip install ray``). On a cluster the
        run directories must be on a file system every node sees.
    workers : int, optional
        Local backend: number of worker processes (default ``os.cpu_count()``, at most the
        number of runs to execute). Ignored by Ray (which schedules by its CPUs). When there
        are several and they fit on this process's CPUs, each is pinned to its own CPU
        (:func:`_worker_cpus`).
    address : str, optional
        Ray cluster address (e.g. ``ray://head:10001`` or ``auto``); local backend: must be None.
    progress : bool
        Show a rich progress bar of runs done / total and one line per finished run.

    Returns
    -------
    list of RunOutcome
        Failed runs are returned, not raised.
    """
    specs = list(specs)
    if backend not in ("local", "ray"):
        raise UserError(f"backend must be 'local' or 'ray', got {backend!r}")
    if backend == "local" and address is not None:
        raise UserError("address is for the ray backend; drop it or use backend='ray'")
    if workers is not None and workers < 1:
        raise UserError(f"workers must be >= 1, got {workers}")
    dirs = [Path(s.run_dir).resolve() for s in specs]
    if len(set(dirs)) != len(dirs):
        dup = next(d for d in dirs if dirs.count(d) > 1)
        raise UserError(f"two runs share the run directory {dup}; give each its own")
    results: dict[int, RunOutcome] = {}
    todo = []
    with _Progress(len(specs), progress) as bar:
        for i, spec in enumerate(specs):
            if is_finished(spec.run_dir):
                d = run_one(spec.name, {}, str(Path(spec.run_dir).resolve()))
                results[i] = _outcome(d)
                bar.advance(results[i])
            else:
                todo.append(i)
        if todo:
            run = _run_local if backend == "local" else _run_ray
            for i, outcome in run([specs[i] for i in todo], todo, workers, address):
                results[i] = outcome
                bar.advance(outcome)
    return [results[i] for i in range(len(specs))]


def _run_local(specs: list[RunSpec], index: list[int], workers: int | None, address):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    jobs = jobs_of(specs, workers or os.cpu_count() or 1)
    n = min(workers or os.cpu_count() or 1, len(jobs))
    env = SINGLE_THREAD_ENV if n > 1 else {}
    payloads = [_payload(s) for s in specs]
    ctx = multiprocessing.get_context("spawn")
    # The environment is set around the pool's start so that the workers begin with it
    # (OpenBLAS and XLA read it when they load); the initializer sets it again in the worker.
    cpus = _worker_cpus(n)
    queue = None
    if cpus is not None:
        queue = ctx.Queue()
        for c in cpus:
            queue.put(c)
    with _sigterm_as_interrupt():
        with environment(env):
            pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_worker,
                                       initargs=(env, queue))
            futures = {pool.submit(run_group, [payloads[k] for k in job], env): job
                       for job in jobs}
        yield from _collect(pool, futures, specs, payloads, index)


def _collect(pool, futures, specs, payloads, index):
    """Yield ``(index, outcome)`` as the pool's runs finish; on Ctrl-C (or SIGTERM, see
    :func:`_sigterm_as_interrupt`) or an error here, stop the workers at once."""
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    try:
        for fut in as_completed(futures):
            job = futures[fut]
            try:
                outcomes = fut.result()
            except BrokenProcessPool as err:  # a worker died (e.g. killed, out of memory)
                outcomes = [{"name": specs[k].name, "run_dir": payloads[k][2],
                             "status": "failed", "wall_time_s": 0.0,
                             "log": str(Path(payloads[k][2]) / LOG_FILE),
                             "error": f"worker process died: {err}"} for k in job]
            for k, d in zip(job, outcomes):
                yield index[k], _outcome(d)
    except BaseException:  # Ctrl-C (or an error here): stop the workers now, not after their runs
        _stop_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """While the block runs, SIGTERM (``kill PID``) raises ``KeyboardInterrupt`` as Ctrl-C does,
    so that the workers are stopped with the sweep. Left at its default, SIGTERM ends the sweep
    at once and its workers go on training, orphaned, in the run folders the next invocation
    resumes. Only the main thread can set a handler; elsewhere the block runs unchanged."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    from otshare.interrupt import interrupt  # never lost inside a gc callback

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _stop_workers(pool) -> None:
    """Terminate a process pool's workers at once (their runs resume from their checkpoints on
    the next invocation). ``ProcessPoolExecutor`` has no public way before Python 3.14
    (``terminate_workers``), so its ``_processes`` are terminated directly."""
    stop = getattr(pool, "terminate_workers", None)
    if stop is not None:
        stop()
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise UserError(
            "backend='ray' needs Ray: pip install ray (or pip install 'otshare[ray]')"
        ) from None
    return ray


def _run_ray(specs: list[RunSpec], index: list[int], workers, address: str | None):
    ray = _import_ray()
    started_here = False
    if not ray.is_initialized():
        if address is None:
            ray.init(include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
        started_here = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_one).options(
            runtime_env={"env_vars": SINGLE_THREAD_ENV})
        payloads = [_payload(s) for s in specs]
        refs = {remote.remote(*p, SINGLE_THREAD_ENV): k for k, p in enumerate(payloads)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            k = refs[ready[0]]
            try:
                d = ray.get(ready[0])
            except Exception as err:  # noqa: BLE001 - the task's process died
                d = {"name": specs[k].name, "run_dir": payloads[k][2], "status": "failed",
                     "wall_time_s": 0.0, "log": str(Path(payloads[k][2]) / LOG_FILE),
                     "error": f"ray task failed: {type(err).__name__}: {err}".splitlines()[0]}
            yield index[k], _outcome(d)
    finally:
        if started_here:
            ray.shutdown()


def outcomes_table(outcomes: Sequence[RunOutcome]) -> list[dict[str, Any]]:
    """Outcomes as plain rows (for JSON)."""
    return [{**dataclasses.asdict(o), "run_dir": str(o.run_dir), "log": str(o.log)}
            for o in outcomes]
