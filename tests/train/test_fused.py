"""The fused path: which runs take it, what its program computes, and what its runs write.

The program's pieces are checked against references where one exists: the rooms against
MiniGrid (tests/envs/test_jax_rooms.py), the buffer against the NumPy buffer
(test_fused_buffer.py), the rules against their NumPy forms (tests/sharing/test_fused_rules.py);
here the wiring between them (which task's rows reach which rule input, which weight reaches
which receiver's update), the evaluation against the host's episode on a fixed room, and the
runs' records, resume and seed axis.
"""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from otshare.agents.settings import learner_setting
from otshare.config import TrainConfig
from otshare.envs import jax_rooms
from otshare.errors import UserError
from otshare.sharing.protocol import FusedRule, ShareDecision
from otshare.train.buffer import Transitions
from otshare.train.fused import program
from otshare.train.fused.buffer import add_device, init_device_buffers
from otshare.train.fused.choice import fused_reason, uses_fused
from otshare.train.fused.run import fused_settings
from otshare.train.kinds import FusedKind, kind_of
from otshare.train.loop import resume, train, train_seeds
from otshare.train.run_dir import read_rows

MC = "OTShare/MultiColorRoom-v0:n_goals=2,size=6,target_color="
TASKS = (MC + "red", MC + "green")


def _config(**kw) -> TrainConfig:
    base = dict(tasks=TASKS, sharing="full", total_steps=2 * 120, eval_every=40,
                eval_episodes=2, groups=("0", "1"))
    base.update(kw)
    sac = dataclasses.replace(learner_setting("sac-stable").hp, learning_starts=50,
                              batch_size=16, buffer_size=200, hidden_sizes=(16,))
    return TrainConfig(**base, sac=sac)


# --------------------------------------------------------------------------- the choice
@pytest.mark.parametrize("rule", ["none", "full", "ot", "cds", "oracle"])
def test_rooms_with_a_replay_learner_and_a_rule_with_a_jax_form_take_the_fused_path(rule):
    config = _config(sharing=rule)
    assert fused_reason(config) is None
    assert uses_fused(config) and isinstance(kind_of(config), FusedKind)


@pytest.mark.parametrize("change, why", [
    (dict(sharing="align"), "the rule align has no JAX form"),
    (dict(share_reward="zero"), "shared rewards"),
    (dict(share_update="mixed"), "mixed into one update"),
    (dict(tasks=("MiniGrid-Empty-5x5-v0", "MiniGrid-Empty-6x6-v0")), "has no JAX form"),
    (dict(tasks=(MC + "red,obs=flat", MC + "green")), "has no JAX form"),
    (dict(algo="ppo", sharing="none"), "trains each task alone"),
])
def test_a_run_with_a_part_that_has_no_jax_form_stays_on_the_host_and_says_why(change, why):
    config = _config(**change)
    assert why in fused_reason(config)
    assert not uses_fused(config)


def test_engine_python_forces_the_host_path_and_engine_fused_refuses_a_run_it_cannot_take():
    assert not uses_fused(_config(engine="python"))
    config = _config(sharing="align", engine="fused")
    assert uses_fused(config)
    with pytest.raises(UserError, match="--engine fused cannot train this run: the rule align"):
        kind_of(config).start(config)


def test_the_first_line_says_which_path(tmp_path, capsys):
    train(_config(total_steps=2 * 60), tmp_path / "f", progress=True)
    train(_config(total_steps=2 * 60, engine="python"), tmp_path / "p", progress=True)
    captured = capsys.readouterr()
    out = captured.out + captured.err
    assert "; fused path (the rounds compiled in JAX)" in out
    assert "; python path (--engine python)" in out


def test_a_comparison_folder_from_before_the_engine_field_is_continued_with_engine_python():
    from otshare.config import config_json
    from otshare.experiments.comparison import flag_for, setting_differences, shared_settings

    base = config_json(_config())
    old = {k: v for k, v in base.items() if k != "engine"}
    stored = shared_settings(old)
    assert setting_differences(stored, shared_settings(base)) == ["engine"]
    assert flag_for(stored, "engine") == "--engine python"


def test_a_run_folder_from_before_the_engine_field_resumes_on_the_host(tmp_path):
    config = _config(total_steps=2 * 80, engine="python")
    run = train(config, tmp_path / "run", progress=False)
    saved = json.loads((run / "config.json").read_text())
    del saved["engine"]
    (run / "config.json").write_text(json.dumps(saved))
    from otshare.train.run_dir import RunPaths, read_run_config

    assert read_run_config(RunPaths(run)).engine == "python"


# --------------------------------------------------------------------------- the wiring
def _tagged_buffers(n: int, rows: int = 30):
    """Buffers whose every stored view of task ``i`` is filled with ``i + 1`` and whose cell
    is ``(i, 10 i)``: a sampled row says which task's buffer it came from."""
    buffers = init_device_buffers(n, 64, (7, 7, 3))
    for _ in range(rows):
        views = jnp.stack([jnp.full((7, 7, 3), i + 1, jnp.uint8) for i in range(n)])
        cells = jnp.asarray([[i, 10 * i] for i in range(n)], jnp.float32)
        step = Transitions(views, jnp.zeros(n, jnp.int32), jnp.zeros(n), views,
                           jnp.zeros(n), cells, jnp.zeros((n, 0)))
        buffers = add_device(buffers, step, jnp.zeros(n, bool), 1, 0.9)
    return buffers


@pytest.mark.parametrize("share_with", ["random", "all"])
def test_the_rule_sees_the_receiver_s_rows_as_own_and_the_partner_s_as_shared(share_with):
    n, k = 3, (1 if share_with == "random" else 2)
    three = "OTShare/MultiColorRoom-v0:n_goals=3,size=6,target_color="
    settings = fused_settings(_config(tasks=(three + "red", three + "green", three + "blue"),
                                      sharing="ot", share_with=share_with, groups=()))
    buffers = _tagged_buffers(n)
    partners = program._partners(settings, jax.random.PRNGKey(3))
    drawn = program.sample_device(buffers, jnp.concatenate([jnp.arange(n), partners.reshape(-1)]),
                                  16, jax.random.PRNGKey(4))
    own = Transitions(*(f[:n] for f in drawn))
    shared = Transitions(*(f[n:] for f in drawn))
    receivers = jnp.tile(jnp.arange(n), k)
    inputs = program._rule_inputs(settings, None, buffers, own, shared, receivers,
                                  partners.reshape(-1), jax.random.PRNGKey(5))
    assert inputs.own.shape == inputs.own_second.shape == (k * n, 16, 147)  # batch_size 16
    np.testing.assert_array_equal(inputs.own[:, :, 0], np.repeat(receivers[:, None] + 1, 16, 1))
    np.testing.assert_array_equal(inputs.own_second[:, :, 0],
                                  np.repeat(receivers[:, None] + 1, 16, 1))
    np.testing.assert_array_equal(inputs.shared[:, :, 0],
                                  np.repeat(partners.reshape(-1)[:, None] + 1, 16, 1))
    assert (np.asarray(partners) != np.arange(n)).all()  # never the receiver itself
    np.testing.assert_array_equal(inputs.groups, settings.groups)


def test_position_features_are_the_stored_cells():
    settings = fused_settings(_config(sharing="ot", ot=dataclasses.replace(
        _config().ot, features="position")))
    buffers = _tagged_buffers(2)
    drawn = program.sample_device(buffers, jnp.asarray([0, 1, 1, 0]), 4, jax.random.PRNGKey(0))
    own = Transitions(*(f[:2] for f in drawn))
    shared = Transitions(*(f[2:] for f in drawn))
    inputs = program._rule_inputs(settings, None, buffers, own, shared, jnp.arange(2),
                                  jnp.asarray([1, 0]), jax.random.PRNGKey(1))
    np.testing.assert_array_equal(inputs.shared[0], np.tile([1.0, 10.0], (4, 1)))
    np.testing.assert_array_equal(inputs.own[0], np.zeros((4, 2)))


def _weight_for_receiver(target: int) -> FusedRule:
    """A rule that shares with receiver ``target`` only (weight 1 there, 0 elsewhere)."""

    def decide(inputs, key):
        w = (inputs.receiver == target).astype(jnp.float32)
        nan = jnp.full(w.shape, jnp.nan, jnp.float32)
        return ShareDecision(w, nan, nan)

    return FusedRule(decide)


def _compiled_update(settings):
    """``program._update`` of ``settings`` compiled (op by op it takes several times longer)."""
    def update(learners, buffers, key):
        return program._update(settings, learners, buffers, key)

    return jax.jit(update)


def _updated_learners(settings, seed=0):
    carry = program.init_carry(settings, seed)
    buffers = _tagged_buffers(settings.n_tasks)
    update = _compiled_update(settings)
    learners, metrics, log = update(carry.learners, buffers, jax.random.PRNGKey(9))
    return learners, log


def test_each_receiver_s_weight_reaches_its_own_share_update_and_no_other():
    settings = fused_settings(_config())
    alone, _ = _updated_learners(dataclasses.replace(settings, skip_share=True))
    to_first, log = _updated_learners(dataclasses.replace(settings, rule=_weight_for_receiver(0)))
    np.testing.assert_array_equal(log[2], [1.0, 0.0])  # the logged mean weight per pair
    leaves = zip(jax.tree.leaves(alone.qf1_params), jax.tree.leaves(to_first.qf1_params))
    for a, b in leaves:
        assert not np.array_equal(a[0], b[0])  # receiver 0 learnt from the shared batch
        np.testing.assert_array_equal(a[1], b[1])  # receiver 1's weight 0: as if alone


def test_the_share_update_learns_from_the_partner_s_batch_not_its_own():
    """With the partner's rows replaced by the receiver's own, the share update is another."""
    settings = fused_settings(_config())
    buffers = _tagged_buffers(2)
    carry = program.init_carry(settings, 0)
    update = _compiled_update(settings)
    learners, _, _ = update(carry.learners, buffers, jax.random.PRNGKey(9))
    same = buffers._replace(data=buffers.data._replace(
        obs=jnp.stack([buffers.data.obs[0]] * 2), next_obs=jnp.stack([buffers.data.obs[0]] * 2)))
    other, _, _ = update(carry.learners, same, jax.random.PRNGKey(9))
    assert not np.array_equal(np.asarray(jax.tree.leaves(learners.qf1_params)[0][1]),
                              np.asarray(jax.tree.leaves(other.qf1_params)[0][1]))


# --------------------------------------------------------------------------- the evaluation
def test_the_evaluation_equals_the_host_evaluation_on_fixed_rooms_with_a_greedy_learner():
    """Fixed layouts and greedy actions leave nothing random: the compiled evaluation's return
    and success per task equal those of the host's evaluation (MiniGrid) of the same learners."""
    from otshare.train.evaluation import evaluate

    config = _config(tasks=("OTShare/EmptyRoom-BottomLeft-v0:size=5",
                            "OTShare/EmptyRoom-TopRight-v0:size=5"), eval_episodes=2,
                     eval_greedy=True, groups=())
    settings = fused_settings(config)
    compiled = jax.jit(lambda learners, key: program._evaluate(settings, learners, key))
    for seed in range(6):  # initial learners of several seeds: some reach a goal, some not
        learners = program.init_carry(settings, seed).learners
        want_ret, want_succ = evaluate(learners, config)
        got_ret, got_succ = compiled(learners, jax.random.PRNGKey(seed))
        np.testing.assert_allclose(np.asarray(got_ret), want_ret, atol=1e-6)
        np.testing.assert_array_equal(np.asarray(got_succ), want_succ)


def test_the_compiled_evaluation_equals_an_episode_loop_for_a_trained_learner():
    short = "OTShare/MultiColorRoom-v0:n_goals=2,size=6,max_steps=12,target_color="
    config = _config(tasks=(short + "red", short + "green"), eval_episodes=4, eval_greedy=True)
    settings = fused_settings(config)
    act = jax.jit(settings.learner.act)
    learners = program.init_carry(settings, 1).learners
    returns, successes = jax.jit(lambda ls, k: program._evaluate(settings, ls, k))(
        learners, jax.random.PRNGKey(2))

    for i, room in enumerate(settings.rooms):
        step = jax.jit(lambda state, action, room=room: jax_rooms.step(room, state, action))
        one = jax.tree.map(lambda x, i=i: x[i], learners)
        key = jax.random.fold_in(jax.random.PRNGKey(2), i)
        rets, succs = [], []
        for e in range(4):
            k_reset, k_act = jax.random.split(jax.random.fold_in(key, e))
            state, view = jax_rooms.reset(room, k_reset)
            total, succ = 0.0, 0.0
            for _ in range(room.max_steps):
                k_act, sub = jax.random.split(k_act)
                action = act(one, view, sub, True)
                state, view, r, term, trunc = step(state, action)
                total += float(r)
                if term or trunc:
                    succ = float(bool(term) and float(r) > 0)
                    break
            rets.append(total)
            succs.append(succ)
        assert float(returns[i]) == pytest.approx(np.mean(rets), abs=1e-6)
        assert float(successes[i]) == pytest.approx(np.mean(succs))


# --------------------------------------------------------------------------- the records
def test_a_fused_run_writes_the_host_path_s_columns_and_pairs(tmp_path):
    fused = train(_config(), tmp_path / "f", progress=False)
    host = train(_config(engine="python"), tmp_path / "p", progress=False)
    f_rows, h_rows = read_rows(fused / "metrics.csv"), read_rows(host / "metrics.csv")
    assert list(f_rows[0]) == list(h_rows[0])
    assert [(r["task"], r["agent_step"]) for r in f_rows] == \
        [(r["task"], r["agent_step"]) for r in h_rows]
    f_share, h_share = read_rows(fused / "sharing.csv"), read_rows(host / "sharing.csv")
    assert [(r["task"], r["other"], r["agent_step"]) for r in f_share] == \
        [(r["task"], r["other"], r["agent_step"]) for r in h_share]
    for row in f_rows:
        if int(row["agent_step"]) > 50:  # past the warm-up: updates and episodes logged
            assert np.isfinite(float(row["qf_loss"]))
    assert (fused / "done.json").is_file()


def test_a_killed_fused_run_resumes_to_the_rows_of_an_uninterrupted_one(tmp_path):
    config = _config()
    whole = read_rows(train(config, tmp_path / "whole", progress=False) / "metrics.csv")

    class Stop(Exception):
        pass

    def stop_after_two(state, rows):
        if state.agent_step >= 80:
            raise Stop

    with pytest.raises(Stop):
        train(config, tmp_path / "cut", progress=False, on_eval=stop_after_two)
    resumed = read_rows(resume(tmp_path / "cut", progress=False) / "metrics.csv")
    assert len(resumed) == len(whole)
    for a, b in zip(resumed, whole):
        for name in ("eval_return", "qf_loss", "train_return", "agent_step"):
            assert a[name] == b[name], name


def test_seeds_in_one_program_give_each_seed_s_own_run(tmp_path):
    configs = [dataclasses.replace(_config(), seed=s) for s in (0, 1)]
    train_seeds(configs, [tmp_path / "s0", tmp_path / "s1"], progress=False)
    alone = train(configs[1], tmp_path / "alone", progress=False)
    together = read_rows(tmp_path / "s1" / "metrics.csv")
    by_itself = read_rows(alone / "metrics.csv")
    for a, b in zip(together, by_itself):
        assert float(a["eval_return"]) == pytest.approx(float(b["eval_return"]), abs=1e-5)
        assert float(a["qf_loss"]) == pytest.approx(float(b["qf_loss"]), rel=1e-4, nan_ok=True)
    other = read_rows(tmp_path / "s0" / "metrics.csv")
    assert [r["qf_loss"] for r in other] != [r["qf_loss"] for r in together]
    json.loads((tmp_path / "s1" / "done.json").read_text())


def _window(settings, rounds: int, seeds=(0,)):
    prog = program.build_program(settings)
    carry = program.init_carries(settings, list(seeds))
    return prog.window(carry, jnp.arange(rounds, dtype=jnp.int32))


def test_the_warm_up_acts_uniformly_and_then_the_policy_acts():
    """Learners whose policy always turns right (action 1): before ``learning_starts`` the
    stored actions are uniform, from it on they are the policy's."""
    tiny = "OTShare/MultiColorRoom-v0:n_goals=2,size=5,max_steps=12,target_color="
    settings = fused_settings(_config(tasks=(tiny + "red", tiny + "green"), sharing="none"))
    settings = dataclasses.replace(settings, hp=dataclasses.replace(
        settings.hp, learning_starts=60, update_frequency=10**6))
    carry = program.init_carries(settings, [0])
    from flax.traverse_util import flatten_dict, unflatten_dict

    flat = flatten_dict(carry.learners.actor_params)
    out = sorted(k for k in flat if k[-1] == "bias")[-1][:-1]  # the output layer's Dense
    flat[out + ("kernel",)] = jnp.zeros_like(flat[out + ("kernel",)])
    flat[out + ("bias",)] = jnp.zeros_like(flat[out + ("bias",)]).at[..., 1].set(50.0)
    carry = carry._replace(learners=carry.learners.replace(actor_params=unflatten_dict(flat)))
    carry, _ = program.build_program(settings).window(carry, jnp.arange(100, dtype=jnp.int32))
    actions = np.asarray(carry.buffers.data.action[0])  # seed 0, (tasks, capacity)
    assert set(np.unique(actions[:, :60])) == {0, 1, 2}
    assert (actions[:, 60:100] == 1).all()


def test_every_logged_episode_return_is_that_episode_s_alone():
    """A room's return is at most 1: returns carried over from earlier episodes exceed it."""
    tiny = "OTShare/MultiColorRoom-v0:n_goals=2,size=5,max_steps=12,target_color="
    settings = fused_settings(_config(tasks=(tiny + "red", tiny + "green"), sharing="none"))
    settings = dataclasses.replace(settings, hp=dataclasses.replace(settings.hp,
                                                                    learning_starts=10**6))
    _, logs = _window(settings, 400)
    ended = np.asarray(logs.ended)
    returns = np.asarray(logs.episode_return)[ended]
    assert ended.sum() > 30 and (returns > 0).sum() > 5  # episodes end, some reach the goal
    assert returns.max() <= 1.0


def test_a_fused_run_s_agents_are_read_back_as_the_host_path_s(tmp_path):
    """``otshare evaluate`` and ``load_policy`` read a fused run's learners from its checkpoint:
    task 1's state is the carry's slice of the last window, and its policy acts."""
    from otshare.train import checkpoint
    from otshare.train.policy import load_learner_state, load_policy

    run = train(_config(total_steps=2 * 80), tmp_path / "run", progress=False)
    _, state = load_learner_state(run, 1)
    saved = checkpoint.read_state(run / "checkpoint.msgpack", "")
    np.testing.assert_array_equal(np.asarray(state.log_alpha), saved["learners"]["log_alpha"][1])
    policy = load_policy(run, 1)
    action = policy(np.zeros((7, 7, 3), np.uint8))
    assert int(action) in (0, 1, 2)


def _tag_check(inputs, key):
    """Weight 1 for a pair whose batches carry the right tasks' tags (_tagged_buffers): own and
    second own from the receiver's buffer, shared from the other task's; else 0."""
    own = jnp.all(inputs.own[:, :, 0] == (inputs.receiver + 1)[:, None], axis=1)
    second = jnp.all(inputs.own_second[:, :, 0] == (inputs.receiver + 1)[:, None], axis=1)
    shared = jnp.all(inputs.shared[:, :, 0] == (inputs.other + 1)[:, None], axis=1)
    w = (own & second & shared).astype(jnp.float32)
    nan = jnp.full(w.shape, jnp.nan, jnp.float32)
    return ShareDecision(w, nan, nan)


@pytest.mark.parametrize("share_with", ["random", "all"])
def test_an_update_hands_the_rule_the_receiver_s_rows_and_the_partner_s(share_with):
    three = "OTShare/MultiColorRoom-v0:n_goals=3,size=6,target_color="
    settings = fused_settings(_config(tasks=(three + "red", three + "green", three + "blue"),
                                      share_with=share_with, groups=()))
    settings = dataclasses.replace(settings, rule=FusedRule(_tag_check, frozenset({"features"})))
    carry = program.init_carry(settings, 0)
    update = _compiled_update(settings)
    _, _, log = update(carry.learners, _tagged_buffers(3), jax.random.PRNGKey(2))
    receivers, others, weight = (np.asarray(x) for x in log[:3])
    assert (receivers != others).all()
    np.testing.assert_array_equal(weight, np.ones_like(weight))


def test_runs_that_differ_only_outside_the_program_share_one_compiled_program():
    from otshare.sharing import CDSConfig
    from otshare.train.fused.run import program_for

    first = program_for(_config(sharing="cds"))
    assert program_for(_config(sharing="cds", seed=4, total_steps=2 * 60, eval_every=20,
                               engine="fused")) is first
    other = program_for(_config(sharing="cds", cds=CDSConfig(quantile=0.25)))
    assert other is not first  # a rule option is in the program
    assert program_for(_config(sharing="cds", eval_episodes=3)) is not first
