"""The run of a replay learner (SAC, DQN): all tasks side by side, in rounds.

Each round is :func:`otshare.train.round.play_round` (act, store, self update, rule, reward
label, share update, window); every ``eval_every`` agent steps the agents are evaluated
(:func:`otshare.train.evaluation.evaluate`), one metrics row per task is built from the window
(:func:`otshare.train.window.window_rows`), a checkpoint holding the whole run state and those
rows is written atomically, and then the rows go to the writers (:mod:`otshare.train.writers`:
the record files, the console, TensorBoard, the user's callback).
"""

from __future__ import annotations

import time

import numpy as np

from otshare.agents.registry import learner_of
from otshare.config import TrainConfig
from otshare.sharing import rule_of
from otshare.sharing.labels import Relabel
from otshare.train.evaluation import evaluate
from otshare.train.round import RoundContext, play_round
from otshare.train.run_dir import RunPaths
from otshare.train.state import RunState, save_state
from otshare.train.steps import overlap_rule, replay_steps
from otshare.train.window import new_window, window_rows
from otshare.train.writers import Callback, make_writers

__all__ = ["round_context", "run_replay"]


def round_context(config: TrainConfig, relabel: Relabel | None, n_actions: int) -> RoundContext:
    """What every round of a replay learner's run uses (:class:`RoundContext`)."""
    learner = learner_of(config)
    module = learner.load()
    return RoundContext(
        learner=module, steps=replay_steps(module), hp=learner.hyper(config),
        rule=rule_of(config), groups=np.asarray(config.group_ids),
        share_reward=config.share_reward, share_with=config.share_with, relabel=relabel,
        overlap=overlap_rule(), n_actions=n_actions, share_update=config.share_update)


def _evaluation(state: RunState, config: TrainConfig, labels: list[str],
                metric_names) -> tuple[list[dict], list[dict]]:
    """Evaluate, build the window's rows, keep them in the state, start a new window."""
    eval_ret, eval_succ = evaluate(state.learners, config)
    rows, share_rows = window_rows(state.window, state.agent_step, state.elapsed, labels,
                                   metric_names, eval_ret, eval_succ)
    state.rows.extend(rows)
    state.share_rows.extend(share_rows)
    state.window = new_window(len(labels))
    return rows, share_rows


def _path_line(config: TrainConfig) -> str:
    """What the opening line adds on the host path: why the fused one is not taken."""
    from otshare.train.fused.choice import fused_reason

    why = "--engine python" if config.engine == "python" else fused_reason(config)
    return f"python path ({why})"


def run_replay(config: TrainConfig, paths: RunPaths, state: RunState, labels: list[str],
               progress: bool, on_eval: Callback | None, relabel: Relabel | None) -> RunState:
    """Rounds until every agent has ``config.agent_steps`` steps: evaluation, checkpoint and
    writers every ``eval_every`` agent steps (module docstring)."""
    # NumPy's BLAS (the sliced projections) otherwise starts threads that spin against XLA's on
    # the same cores: whole runs were 6-7x slower on a loaded 2-core machine (benchmarks/NOTES.md).
    from threadpoolctl import threadpool_limits

    from otshare.train.progress import TrainProgress, describe

    ctx = round_context(config, relabel, state.envs[0].action_space.n)
    total = config.agent_steps
    with TrainProgress(total, labels, enabled=progress, start=state.agent_step) as bar, \
            threadpool_limits(limits=1, user_api="blas"):
        writers = make_writers(config, paths, bar, on_eval)
        try:
            bar.print(describe(config, paths.root, state.agent_step or None)
                      + f"; {_path_line(config)}")
            while state.agent_step < total:
                t0 = time.perf_counter()
                play_round(state, ctx)
                state.elapsed += time.perf_counter() - t0
                if state.agent_step % config.eval_every == 0 or state.agent_step == total:
                    rows, share_rows = _evaluation(state, config, labels,
                                                   ctx.learner.METRIC_NAMES)
                    save_state(paths, state)  # the checkpoint holds the rows before they go out
                    for writer in writers:
                        writer.write(rows, share_rows, state)
                elif state.agent_step % 100 < state.streams:
                    bar.update(state.agent_step, None)
        finally:
            for writer in writers:
                writer.close()
    return state
