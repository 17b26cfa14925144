"""What the trainer wires together: what it stores, which batch each update sees, which weight.

The tasks are scripted (``_scripted_env``): every observation carries its task's marker, episode,
step and last action, so a stored transition can be checked field by field and a batch can be
told apart by the buffer it came from. With a replay buffer of capacity 1, every batch is ``B``
copies of the newest transition, so the update a round must make is known without replaying the
trainer's random draws.
"""

import dataclasses

import jax
import numpy as np
import pytest
from _scripted_env import TERM_LEN, TRUNC_LEN, n_step_row, relabelled, reward, tasks

from otshare.agents import sac
from otshare.agents.networks import spec_from_spaces
from otshare import checks
from otshare.config import TrainConfig
from otshare import sharing as sharing_rules
from otshare.sharing import RULES, RuleEntry, ShareDecision, decide
from otshare.sharing.align import AlignRule
from otshare.train import replay, train
from otshare.train.tasks import make_task_env
from otshare.config import parse_task

L = 6  # learning_starts: the one update round of a run of L agent steps happens at step L
B = 8


def _config(n: int, sharing: str = "stub", share_with: str = "random", share_reward="source",
            **sac_kw) -> TrainConfig:
    sac_cfg = sac.SACConfig(buffer_size=1, batch_size=B, learning_starts=L, **sac_kw)
    return TrainConfig(tasks=tasks(n), sharing=sharing, share_with=share_with, seed=3,
                       share_reward=share_reward, total_steps=n * L, eval_every=L - 1,
                       eval_episodes=1, sac=sac_cfg)


def _run(config: TrainConfig, out) -> list:
    """Train and return the run state seen at each evaluation (learners, buffers, step)."""
    seen = []
    train(config, out, progress=False,
          on_eval=lambda state, rows: seen.append(dataclasses.replace(state)))
    return seen


class StubRule:
    """A rule of known weights (per pair, or per sample if 2-D) that records what it was given."""

    features = "obs"

    def __init__(self, weights, measures=True, needs=None, d_self=None, d_share=None):
        self.weights = np.asarray(weights, np.float64)
        self.needs = frozenset({"features"} if measures else ()) if needs is None else needs
        self.d = (d_self, d_share)  # per pair, NaN if not given
        self.calls = []
        self.inputs = []

    def init_state(self, n_tasks):
        return None

    def needs_now(self, state, receivers, others):
        return self.needs

    def __call__(self, inputs, state, rng):
        self.calls.append((np.array(inputs.own), np.array(inputs.own_second),
                           np.array(inputs.shared)))
        self.inputs.append(inputs)
        k = len(inputs.receiver)
        w = self.weights if self.weights.ndim == 2 else np.resize(self.weights, k)
        d = [np.full(k, np.nan) if x is None else np.resize(np.asarray(x, np.float64), k)
             for x in self.d]
        return ShareDecision(w, *d), state


def register(monkeypatch, rule, name="stub"):
    """``rule`` in the registry under ``name``, as a rule module's one registry line does."""
    monkeypatch.setitem(RULES, name, RuleEntry(name, "a test's rule", make=lambda options: rule))


@pytest.fixture
def stub(monkeypatch):
    holder = {}

    def install(weights, measures=True, needs=None, d_self=None, d_share=None):
        rule = StubRule(weights, measures, needs, d_self, d_share)
        register(monkeypatch, rule)
        holder["rule"] = rule
        return rule

    return install


def _one_task(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def _batch_of(buffers, task: int) -> sac.Batch:
    """``B`` copies of the one transition a capacity-1 buffer holds for ``task``."""
    d = buffers.data
    rep = lambda x: np.repeat(x[task, :1], B, axis=0)  # noqa: E731
    return sac.Batch(rep(d.obs), rep(d.action), rep(d.reward), rep(d.next_obs),
                     rep(d.terminated))


def _after_self_update(before, buffers, i: int):
    """Task ``i``'s learner after the round's self update: SAC's update on its own batch from
    its state at the evaluation ``before``."""
    state = _one_task(before.learners, i)
    state, _ = sac.update(state, _batch_of(buffers, i), np.ones(B, np.float32), jax.random.key(0))
    return state


def _assert_same_state(got, want, rtol=1e-5, atol=1e-6):
    for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=rtol, atol=atol)


def _differs(a, b, rtol=1e-5, atol=1e-6) -> bool:
    return any(not np.allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=atol)
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


# --------------------------------------------------------------------------- what is stored
def test_stored_transitions_match_the_scripted_environment(tmp_path):
    # no updates (learning never starts): the buffer holds exactly what the envs produced; a
    # config the checks refuse to users (no update would happen), built unchecked on purpose
    n, steps = 2, 40
    config = checks.unchecked(TrainConfig, tasks=tasks(n), sharing="none", seed=0, total_steps=n * steps,
                         eval_every=steps, eval_episodes=1,
                         sac=sac.SACConfig(buffer_size=64, batch_size=4, learning_starts=10**6))
    (state,) = _run(config, tmp_path / "run")
    buf = state.buffers
    assert buf.size == steps
    d = buf.data
    ends = {"truncated": 0, "terminated": 0}
    for i in range(n):
        for t in range(steps):
            marker, episode, step, _ = d.obs[i, t]
            a = int(d.action[i, t])
            assert marker == i
            term = episode % 2 == 1 and step + 1 == TERM_LEN
            trunc = episode % 2 == 0 and step + 1 == TRUNC_LEN
            np.testing.assert_array_equal(d.next_obs[i, t], [i, episode, step + 1, a])
            assert d.reward[i, t] == pytest.approx(reward(step + 1, a, term))
            assert d.terminated[i, t] == float(term)  # a time-limit cut is not terminal
            if t + 1 < steps:  # the next stored obs starts a new episode after an end
                want = [i, episode + 1, 0, -1] if term or trunc else [i, episode, step + 1, a]
                np.testing.assert_array_equal(d.obs[i, t + 1], want)
            ends["terminated"] += term
            ends["truncated"] += trunc
    assert ends["terminated"] >= 4 and ends["truncated"] >= 4  # both kinds of episode end occur


def test_n_step_rows_sum_rewards_until_the_episode_ends(tmp_path):
    n, steps, n_step, gamma = 2, 40, 3, 0.9
    # storage only: no update on purpose (a config the checks refuse to users)
    config = checks.unchecked(TrainConfig, tasks=tasks(n), sharing="none", seed=1,
                              total_steps=n * steps,
                         eval_every=steps, eval_episodes=1,
                         sac=sac.SACConfig(buffer_size=64, batch_size=4, learning_starts=10**6,
                                           n_step=n_step, gamma=gamma))
    (state,) = _run(config, tmp_path / "run")
    d = state.buffers.data
    for i in range(n):
        for t in range(steps):
            _, episode, step, _ = d.obs[i, t]
            acts = d.action[i, t:t + n_step]
            m, want, term = n_step_row(episode, step, n_step, steps - t, acts, gamma)
            assert d.steps[i, t] == m
            assert d.reward[i, t] == pytest.approx(want, rel=1e-6)
            np.testing.assert_array_equal(d.next_obs[i, t], [i, episode, step + m, acts[m - 1]])
            assert d.terminated[i, t] == term


@pytest.mark.slow
def test_n_step_batches_bootstrap_with_gamma_to_the_m(stub, tmp_path, monkeypatch):
    # the one update round (at step L) sees the final buffer: every sample of its own and shared
    # batches must be a stored row, with the discount gamma ** (rewards summed in that row)
    stub([0.5, 0.5], measures=False)
    seen = []
    real_steps = replay.replay_steps

    def with_spy(module):  # the round's fused self+share step, watched
        steps = real_steps(module)

        def spy(states, batch, shared, weights, key):
            seen.append((jax.device_get(batch), jax.device_get(shared)))
            return steps.share_step(states, batch, shared, weights, key)

        return steps._replace(share_step=spy)

    monkeypatch.setattr(replay, "replay_steps", with_spy)
    monkeypatch.setattr(replay, "overlap_rule", lambda: False)  # the fused call
    config = TrainConfig(tasks=tasks(2), sharing="stub", seed=2, total_steps=2 * 12,
                         eval_every=12, eval_episodes=1,
                         sac=sac.SACConfig(buffer_size=64, batch_size=16, learning_starts=12,
                                           n_step=3, gamma=0.9))
    (state,) = _run(config, tmp_path / "run")
    d = state.buffers.data
    (batch, shared), = seen
    assert batch.discount is not None and shared.discount is not None
    checked = set()
    for task_batches in ((batch, None), (shared, 0)):
        b, lead = task_batches
        obs = b.obs if lead is None else b.obs[lead]
        for i in range(2):
            for j in range(obs.shape[1]):
                task = int(obs[i, j, 0])
                (row,) = np.nonzero((d.obs[task] == obs[i, j]).all(-1))[0]
                disc = b.discount[i, j] if lead is None else b.discount[lead][i, j]
                assert disc == pytest.approx(0.9 ** d.steps[task, row], rel=1e-6)
                checked.add(int(d.steps[task, row]))
    assert checked >= {1, 3}  # returns of full length and ones cut by an episode end


@pytest.mark.slow
def test_n_step_shared_rows_are_relabelled_with_the_receivers_n_step_return(stub, tmp_path,
                                                                            monkeypatch):
    # the one update round sees the final buffer: every shared sample is a stored row of the
    # partner, and with --share-reward relabel its reward must be the receiver's reward function
    # summed over the row's steps (discounted, cut where the receiver's episode would end)
    stub([0.5, 0.5], measures=False)
    seen = []
    real_steps = replay.replay_steps

    def with_spy(module):
        steps = real_steps(module)

        def spy(states, batch, shared, weights, key):
            seen.append(jax.device_get(shared))
            return steps.share_step(states, batch, shared, weights, key)

        return steps._replace(share_step=spy)

    monkeypatch.setattr(replay, "replay_steps", with_spy)
    monkeypatch.setattr(replay, "overlap_rule", lambda: False)
    gamma = 0.9
    config = TrainConfig(tasks=tasks(2), sharing="stub", seed=2, total_steps=2 * 12,
                         eval_every=12, eval_episodes=1, share_reward="relabel",
                         sac=sac.SACConfig(buffer_size=64, batch_size=32, learning_starts=12,
                                           n_step=3, gamma=gamma))
    (state,) = _run(config, tmp_path / "run")
    d = state.buffers.data
    assert d.info.shape[-1] == 3  # one record (t) per summed step
    (shared,) = seen
    checked = set()
    for receiver in range(2):
        for j in range(shared.obs.shape[2]):
            task, episode, step, _ = shared.obs[0, receiver, j]
            assert task == 1 - receiver
            (row,) = np.nonzero((d.obs[int(task)] == shared.obs[0, receiver, j]).all(-1))[0]
            m = int(d.steps[int(task), row])
            want_r, want_d = 0.0, 0.0
            for k in range(m):  # the steps summed in the row end at t = step + 1 + k
                r, ends = relabelled(receiver, step + 1 + k)
                want_r += gamma**k * float(r)
                if ends:
                    want_d = 1.0
                    break
            assert shared.reward[0, receiver, j] == pytest.approx(want_r, rel=1e-6)
            assert shared.terminated[0, receiver, j] == want_d
            checked.add((m, want_d))
    assert {(3, 0.0), (3, 1.0)} <= checked  # full returns, and ones cut by the receiver's end


# --------------------------------------------------------------------------- the share update
@pytest.mark.slow
@pytest.mark.parametrize("overlap", [True, False])
@pytest.mark.parametrize("measures", [True, False])
def test_share_update_is_sac_update_on_the_partner_batch_with_the_rule_weight(
        overlap, measures, stub, tmp_path, monkeypatch):
    monkeypatch.setattr(replay, "overlap_rule", lambda: overlap)
    rule = stub([0.37, 0.81], measures)
    before, after = _run(_config(2), tmp_path / "run")
    assert before.agent_step == L - 1 and after.agent_step == L
    buf = after.buffers
    if measures:
        (own, own_second, shared), = rule.calls
        for i in range(2):  # the rule measured the receiver's own batches and the partner's
            assert set(own[i][:, 0]) == {i} and set(own_second[i][:, 0]) == {i}
            assert set(shared[i][:, 0]) == {1 - i}
    for i, w in enumerate((0.37, 0.81)):
        state = _one_task(before.learners, i)
        state, _ = sac.update(state, _batch_of(buf, i), np.ones(B, np.float32), jax.random.key(0))
        want, _ = sac.update(state, _batch_of(buf, 1 - i), np.full(B, w, np.float32),
                             jax.random.key(0))
        got = _one_task(after.learners, i)
        _assert_same_state(got, want)
        # the check can tell the partner's batch from the own one, and w from 1
        own_again, _ = sac.update(state, _batch_of(buf, i), np.full(B, w, np.float32),
                                  jax.random.key(0))
        unweighted, _ = sac.update(state, _batch_of(buf, 1 - i), np.ones(B, np.float32),
                                   jax.random.key(0))
        assert _differs(want, own_again) and _differs(want, unweighted)


@pytest.mark.slow
@pytest.mark.parametrize("overlap", [True, False])
def test_share_with_all_updates_on_every_partner_in_turn_with_its_weight(overlap, stub, tmp_path,
                                                                         monkeypatch):
    monkeypatch.setattr(replay, "overlap_rule", lambda: overlap)
    weights = np.array([[0.2, 0.5, 0.9], [0.7, 0.3, 0.6]])  # [s, i]: s-th share update of task i
    rule = stub(weights.ravel())
    before, after = _run(_config(3, share_with="all"), tmp_path / "run")
    (_, _, shared), = rule.calls
    buf = after.buffers
    for i in range(3):
        partners = [(i + s + 1) % 3 for s in range(2)]
        assert [set(shared[s * 3 + i][:, 0]) for s in range(2)] == [{p} for p in partners]
        state = _one_task(before.learners, i)
        state, _ = sac.update(state, _batch_of(buf, i), np.ones(B, np.float32), jax.random.key(0))
        for s, j in enumerate(partners):
            state, _ = sac.update(state, _batch_of(buf, j), np.full(B, weights[s, i], np.float32),
                                  jax.random.key(0))
        _assert_same_state(_one_task(after.learners, i), state)


@pytest.mark.slow
def test_random_partner_is_another_task_and_its_batch_is_the_one_trained_on(stub, tmp_path):
    rule = stub([0.5, 0.6, 0.7])
    before, after = _run(_config(3), tmp_path / "run")
    (_, _, shared), = rule.calls
    buf = after.buffers
    for i in range(3):
        (j,) = set(shared[i][:, 0].astype(int))
        assert j != i
        state = _one_task(before.learners, i)
        state, _ = sac.update(state, _batch_of(buf, i), np.ones(B, np.float32), jax.random.key(0))
        state, _ = sac.update(state, _batch_of(buf, j), np.full(B, [0.5, 0.6, 0.7][i], np.float32),
                              jax.random.key(0))
        _assert_same_state(_one_task(after.learners, i), state)


@pytest.mark.slow
def test_the_none_rule_makes_only_self_updates(tmp_path):
    before, after = _run(_config(2, sharing="none"), tmp_path / "run")
    for i in range(2):
        want, _ = sac.update(_one_task(before.learners, i), _batch_of(after.buffers, i),
                             np.ones(B, np.float32), jax.random.key(0))
        _assert_same_state(_one_task(after.learners, i), want)


@pytest.mark.slow
def test_init_state_is_what_sac_init_gives(tmp_path):
    # the round tests above start from the learners seen at step L - 1: make sure those are the
    # untouched initial learners (no update happened before learning_starts)
    config = _config(2, sharing="none")
    before, _ = _run(config, tmp_path / "run")
    env = make_task_env(parse_task(config.tasks[0]))
    spec = spec_from_spaces(env.observation_space, env.action_space)
    _, *keys = jax.random.split(jax.random.PRNGKey(config.seed), 3)
    for i, k in enumerate(keys):
        _assert_same_state(_one_task(before.learners, i), sac.init(k, spec, config.sac), 0, 0)


# --------------------------------------------------------------------------- labels, samples, Q
def _relabelled_batch(buffers, source: int, receiver: int, mode: str) -> sac.Batch:
    b = _batch_of(buffers, source)
    if mode == "zero":
        return b._replace(reward=np.zeros(B, np.float32))
    if mode == "relabel":  # the receiver's reward function on the source's step (info: t)
        t = buffers.data.info[source, 0, 0]
        r, d = relabelled(receiver, np.full(B, t))
        return b._replace(reward=r.astype(np.float32), terminated=d)
    return b


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["source", "zero", "relabel"])
@pytest.mark.parametrize("overlap", [True, False])
def test_shared_batch_carries_the_reward_label(mode, overlap, stub, tmp_path, monkeypatch):
    monkeypatch.setattr(replay, "overlap_rule", lambda: overlap)
    stub([0.6, 0.9])
    before, after = _run(_config(2, share_reward=mode), tmp_path / "run")
    buf = after.buffers
    assert buf.data.info.shape[-1] == (1 if mode == "relabel" else 0)
    for i, w in enumerate((0.6, 0.9)):
        state = _one_task(before.learners, i)
        state, _ = sac.update(state, _batch_of(buf, i), np.ones(B, np.float32), jax.random.key(0))
        shared = _relabelled_batch(buf, 1 - i, i, mode)
        want, _ = sac.update(state, shared, np.full(B, w, np.float32), jax.random.key(0))
        _assert_same_state(_one_task(after.learners, i), want)
        if mode != "source":  # the label changes the update
            plain, _ = sac.update(state, _batch_of(buf, 1 - i), np.full(B, w, np.float32),
                                  jax.random.key(0))
            assert _differs(want, plain)


def test_per_sample_weights_reach_the_share_update(stub, tmp_path):
    # (pairs, B) weights; every sample of a capacity-1 batch is the same transition, so the
    # update equals one with each pair's mean weight on every sample
    w = np.zeros((2, B))
    w[0, ::2], w[1, :3] = 1.0, 0.5
    stub(w, measures=False)
    before, after = _run(_config(2), tmp_path / "run")
    for i in range(2):
        state = _after_self_update(before, after.buffers, i)
        want, _ = sac.update(state, _batch_of(after.buffers, 1 - i), w[i].astype(np.float32),
                             jax.random.key(0))
        _assert_same_state(_one_task(after.learners, i), want)
    logged = {r["task"]: r["share_weight"] for r in after.share_rows}  # the mean per pair
    assert logged == {tasks(2)[0]: pytest.approx(0.5), tasks(2)[1]: pytest.approx(1.5 / B)}


@pytest.mark.slow
@pytest.mark.parametrize("n, share_with", [(2, "random"), (3, "all")])
def test_q_values_are_the_receivers_critic_after_its_self_update(n, share_with, stub, tmp_path):
    # with --share-with all there are (n - 1) * n pairs, p = s * n + i: the s-th partner of
    # receiver i; every pair's Q must be its own receiver's critic on its own partner's batch
    rule = stub([1.0] * n, needs=frozenset({"q_values"}))
    before, after = _run(_config(n, share_with=share_with), tmp_path / "run")
    (inputs,) = rule.inputs
    k = n - 1 if share_with == "all" else 1
    assert inputs.own.shape == (k * n, 0, 0)  # features are not computed for this rule
    assert len({(int(i), int(j)) for i, j in zip(inputs.receiver, inputs.other)}) == k * n
    for p, (i, j) in enumerate(zip(inputs.receiver, inputs.other)):
        state = _after_self_update(before, after.buffers, i)
        for batch, got in ((_batch_of(after.buffers, i), inputs.q_own[p]),
                           (_batch_of(after.buffers, j), inputs.q_shared[p])):
            q1, _ = sac.q_values(state, batch.obs)
            np.testing.assert_allclose(got, np.asarray(q1)[np.arange(B), batch.action],
                                       rtol=1e-5, atol=1e-6)


def _flat_critic_grad(state, batch) -> np.ndarray:
    leaves = jax.tree.leaves(sac.critic_grad(state, batch))
    return np.concatenate([np.asarray(x, np.float64).ravel() for x in leaves])


def _cos(a, b) -> float:
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


def _one_round_of_a_need(need: str, n: int, share_with: str, mode: str, stub, tmp_path):
    """A run of one update round with a stub rule that needs only ``need``: the learners and
    buffers before and after it, and the rule's inputs, checked to hold every pair once and no
    batch the rule did not ask for."""
    rule = stub([1.0] * n, needs=frozenset({need}))
    before, after = _run(_config(n, share_with=share_with, share_reward=mode), tmp_path / "run")
    (inputs,) = rule.inputs
    k = n - 1 if share_with == "all" else 1
    assert inputs.own.shape == (k * n, 0, 0) and inputs.q_own is None  # only what it needs
    assert len({(int(i), int(j)) for i, j in zip(inputs.receiver, inputs.other)}) == k * n
    return before, after, inputs


@pytest.mark.slow
@pytest.mark.parametrize("n, share_with, mode", [(2, "random", "relabel"), (3, "all", "source")])
def test_alignment_is_the_cosine_of_the_receivers_critic_gradients_after_its_self_update(
        n, share_with, mode, stub, tmp_path):
    # pair p = s * n + i: receiver i's critic, after its self update, on its own batch and on
    # its partner's batch as the share update sees it (with the run's reward label)
    before, after, inputs = _one_round_of_a_need("alignment", n, share_with, mode, stub,
                                                 tmp_path)
    buf = after.buffers
    for p, (i, j) in enumerate(zip(inputs.receiver, inputs.other)):
        state = _after_self_update(before, buf, i)
        g_own = _flat_critic_grad(state, _batch_of(buf, i))
        want = _cos(g_own, _flat_critic_grad(state, _relabelled_batch(buf, j, i, mode)))
        assert inputs.align_share[p] == pytest.approx(want, abs=2e-5)
        # a capacity-1 buffer: the second own batch is the own batch again
        assert inputs.align_self[p] == pytest.approx(1.0, abs=2e-5)
        if mode != "source":  # the label changes the gradient
            plain = _cos(g_own, _flat_critic_grad(state, _batch_of(buf, j)))
            assert abs(plain - want) > 1e-3  # far beyond the 2e-5 above


@pytest.mark.slow
@pytest.mark.parametrize("n, share_with, mode", [(2, "random", "relabel"), (3, "all", "zero")])
def test_td_errors_are_the_receivers_critic_after_its_self_update_on_the_labelled_rows(
        n, share_with, mode, stub, tmp_path):
    # pair p = s * n + i: receiver i's TD errors, after its self update, on its own batch and
    # on its partner's batch as the share update sees it (with the run's reward label)
    before, after, inputs = _one_round_of_a_need("td_errors", n, share_with, mode, stub,
                                                 tmp_path)
    assert inputs.align_share is None
    buf = after.buffers
    for p, (i, j) in enumerate(zip(inputs.receiver, inputs.other)):
        state = _after_self_update(before, buf, i)
        shared = _relabelled_batch(buf, j, i, mode)
        np.testing.assert_allclose(inputs.td_own[p], sac.td_errors(state, _batch_of(buf, i)),
                                   rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(inputs.td_shared[p], sac.td_errors(state, shared),
                                   rtol=1e-5, atol=1e-6)
        plain = np.asarray(sac.td_errors(state, _batch_of(buf, j)))
        assert np.abs(plain - np.asarray(inputs.td_shared[p])).max() > 1e-3  # the label counts


@pytest.mark.slow
def test_alignments_second_own_batch_is_a_new_draw_of_the_receivers_own_buffer(
        stub, tmp_path, monkeypatch):
    # a buffer of 6 distinct transitions per task (the capacity-1 test above cannot tell the
    # second own batch from the first): D_self's second batch must be another draw from the
    # receiver's own buffer, and align_self the cosine of the gradients on the two batches
    rule = stub([1.0, 1.0], needs=frozenset({"alignment"}))
    seen = {}
    real_steps = replay.replay_steps

    def with_spy(module):
        steps = real_steps(module)

        def self_spy(states, batch, key):
            seen["self"] = jax.device_get(batch)
            return steps.self_step(states, batch, key)

        def align_spy(states, own, second, shared):
            seen["align"] = jax.device_get((own, second, shared))
            return steps.alignment(states, own, second, shared)

        return steps._replace(self_step=self_spy, alignment=align_spy)

    monkeypatch.setattr(replay, "replay_steps", with_spy)
    config = _config(2)
    config = dataclasses.replace(config, sac=dataclasses.replace(config.sac, buffer_size=64))
    before, after = _run(config, tmp_path / "run")
    (inputs,) = rule.inputs
    own, second, _ = seen["align"]
    for field in ("obs", "action", "reward"):  # the self update's own batch
        np.testing.assert_array_equal(getattr(own, field), getattr(seen["self"], field))
    for i in range(2):
        mine = jax.tree.map(lambda x: x[i], own)
        again = jax.tree.map(lambda x: x[i], second)
        assert (np.asarray(again.obs)[:, 0] == i).all()  # the receiver's own buffer
        assert not np.array_equal(np.asarray(again.obs), np.asarray(mine.obs))  # a new draw
        state = _one_task(before.learners, i)
        state, _ = sac.update(state, mine, np.ones(B, np.float32), jax.random.key(0))
        want = _cos(_flat_critic_grad(state, mine), _flat_critic_grad(state, again))
        assert abs(want - 1.0) > 1e-3  # two different batches: the check can fail
        assert inputs.align_self[i] == pytest.approx(want, abs=2e-5)


def _spy_alignment(monkeypatch, rule) -> list:
    """Record, per call of ``ReplaySteps.alignment``, the update round it ran in (the number of
    rule calls before it) and the cosines it returned."""
    measured = []
    real_steps = replay.replay_steps

    def with_spy(module):
        steps = real_steps(module)

        def align_spy(states, own, second, shared):
            out = steps.alignment(states, own, second, shared)
            measured.append((len(rule.inputs), *(np.asarray(x, np.float64) for x in out)))
            return out

        return steps._replace(alignment=align_spy)

    monkeypatch.setattr(replay, "replay_steps", with_spy)
    return measured


class SpyRule:
    """A registered rule's behaviour, with every call's inputs and decision recorded."""

    def __init__(self, rule):
        self.rule, self.needs = rule, rule.needs
        self.inputs, self.decisions = [], []

    def init_state(self, n_tasks):
        return self.rule.init_state(n_tasks)

    def needs_now(self, state, receivers, others):
        return self.rule.needs_now(state, receivers, others)

    def __call__(self, inputs, state, rng):
        decision, state = self.rule(inputs, state, rng)
        self.inputs.append(inputs)
        self.decisions.append(decision)
        return decision, state


class _LastSpy:
    """The inputs of the last rule made of ``spies`` (for :func:`_spy_alignment`)."""

    def __init__(self, spies):
        self.spies = spies

    @property
    def inputs(self):
        return self.spies[-1].inputs


@pytest.mark.slow
@pytest.mark.parametrize("share_with", ["random", "all"])
def test_align_every_m_rounds_measures_then_keeps_each_pairs_last_cosines(
        share_with, tmp_path, monkeypatch):
    # --align.every 3 over 10 update rounds: a round measures iff it is the 0th, 3rd, 6th, 9th
    # or one of its drawn pairs was never measured; every round weighs each drawn pair by its
    # cosines from the last round that measured that pair (logged as 1 - cos)
    n, every, rounds = 3, 3, 10
    spies = []  # the align rule made from the config's options, as the registry makes it
    monkeypatch.setitem(RULES, "stub", RuleEntry(
        "stub", "align, watched", make=lambda options: spies.append(SpyRule(AlignRule(options)))
        or spies[-1], options_field="align"))
    config = dataclasses.replace(_config(n, share_with=share_with),
                                 total_steps=n * (L + rounds - 1),
                                 align=sharing_rules.AlignConfig(every=every))
    rule = _LastSpy(spies)
    measured = _spy_alignment(monkeypatch, rule)
    _run(config, tmp_path / "run")
    rule = spies[-1]  # the trainer's
    assert len(rule.inputs) == rounds
    calls = {r: (cs, csh) for r, cs, csh in measured}
    last = {}  # (receiver, other) -> (cos_self, cos_share) when last measured
    for r, (inputs, decision) in enumerate(zip(rule.inputs, rule.decisions)):
        pairs = list(zip(inputs.receiver.tolist(), inputs.other.tolist()))
        assert (r in calls) == (r % every == 0 or any(p not in last for p in pairs)), r
        assert (inputs.align_self is not None) == (r in calls), r  # measured only when due
        if r in calls:
            cos_self, cos_share = calls[r]
            for p, (i, j) in enumerate(pairs):  # pair p = s * n + i
                last[(i, j)] = (cos_self[i], cos_share[i, p // n])
        for p, pair in enumerate(pairs):
            used = (1 - decision.d_self[p], 1 - decision.d_share[p])
            assert used == pytest.approx(last[pair], abs=1e-12), (r, pair)
    assert len(calls) < rounds  # some rounds kept the cosines: the check above can fail
    assert len(calls) >= -(-rounds // every)
    if share_with == "all":  # every pair drawn each round: exactly every 3rd round measures
        assert sorted(calls) == [0, 3, 6, 9]


@pytest.mark.slow
def test_a_run_of_align_every_m_resumes_to_the_uninterrupted_rows(tmp_path, read_rows,
                                                                  kill_and_resume):
    # the kept cosines and the round count are in the checkpoint: after a kill at step 10 the
    # run measures on the same rounds and weighs each pair as the uninterrupted run does
    config = TrainConfig(tasks=tasks(3), sharing="align", seed=4, total_steps=3 * 24,
                         eval_every=5, eval_episodes=1, align=sharing_rules.AlignConfig(every=4),
                         sac=sac.SACConfig(buffer_size=32, batch_size=B, learning_starts=L))
    train(config, tmp_path / "whole", progress=False)
    kill_and_resume(config, tmp_path / "killed", 10)
    for name in ("sharing.csv", "metrics.csv"):
        got = read_rows(tmp_path / "killed" / name, timing=False)
        want = read_rows(tmp_path / "whole" / name, timing=False)
        assert len(want) > 3 and got == want, name


@pytest.mark.slow
def test_oracle_rule_shares_within_declared_groups_only(tmp_path):
    config = dataclasses.replace(_config(4, sharing="none", share_with="all"), sharing="oracle",
                                 groups=("0+2", "1+3"))
    before, after = _run(config, tmp_path / "run")
    weights = {(r["task"], r["other"]): r["share_weight"] for r in after.share_rows}
    t = tasks(4)
    for i in range(4):
        for j in range(4):
            if i != j:
                assert weights[(t[i], t[j])] == (1.0 if i % 2 == j % 2 else 0.0)


@pytest.mark.slow
def test_per_sample_weights_reach_the_share_update_on_distinct_samples(stub, tmp_path,
                                                                      monkeypatch):
    # a buffer of 6 distinct transitions per task: the share update must weigh each sample of
    # the partner's batch by its own weight (a cds mask), not by the pair's mean weight
    w = np.zeros((2, B))
    w[0, ::2], w[1, :3] = 1.0, 0.5
    stub(w, measures=False)
    seen = []
    real_steps = replay.replay_steps

    def with_spy(module):  # the round's fused self+share step, watched
        steps = real_steps(module)

        def spy(states, batch, shared, weights, key):
            seen.append((jax.device_get(batch), jax.device_get(shared), np.array(weights)))
            return steps.share_step(states, batch, shared, weights, key)

        return steps._replace(share_step=spy)

    monkeypatch.setattr(replay, "replay_steps", with_spy)
    monkeypatch.setattr(replay, "overlap_rule", lambda: False)  # the fused call
    config = _config(2)
    config = dataclasses.replace(config, sac=dataclasses.replace(config.sac, buffer_size=64))
    before, after = _run(config, tmp_path / "run")
    (batch, shared, weights), = seen
    np.testing.assert_array_equal(weights, w[None].astype(np.float32))  # (k, n, B) as given
    for i in range(2):
        own = jax.tree.map(lambda x: x[i], batch)
        other = jax.tree.map(lambda x: x[0, i], shared)
        assert len({tuple(o) for o in np.asarray(other.obs)}) > 1  # samples that differ
        state = _one_task(before.learners, i)
        state, _ = sac.update(state, own, np.ones(B, np.float32), jax.random.key(0))
        want, _ = sac.update(state, other, w[i].astype(np.float32), jax.random.key(0))
        _assert_same_state(_one_task(after.learners, i), want)
        mean_weighted, _ = sac.update(state, other, np.full(B, w[i].mean(), np.float32),
                                      jax.random.key(0))
        assert _differs(want, mean_weighted)  # the check tells the two apart


@pytest.mark.slow
def test_metrics_rows_average_the_share_decisions_of_their_receiver(stub, tmp_path):
    # --share-with all on 3 tasks: pair p = s * 3 + i is receiver i's s-th partner; a task's
    # row in metrics.csv averages its own pairs (as receiver), not the pairs it was shared from
    weights = np.array([[0.2, 0.5, 0.9], [0.7, 0.3, 0.6]])
    stub(weights.ravel(), d_self=2 * weights.ravel() + 1, d_share=10 * weights.ravel())
    _, after = _run(_config(3, share_with="all"), tmp_path / "run")
    rows = {r["task_index"]: r for r in after.rows if r["agent_step"] == L}
    for i, want in enumerate([(0.2 + 0.7) / 2, (0.5 + 0.3) / 2, (0.9 + 0.6) / 2]):
        assert rows[i]["share_weight"] == pytest.approx(want)
        assert rows[i]["d_self"] == pytest.approx(2 * want + 1)
        assert rows[i]["d_share"] == pytest.approx(10 * want)


def test_each_evaluation_episode_resets_with_its_own_seed(tmp_path, monkeypatch):
    # evaluate's contract: episode e of task i resets with 10**6 * (seed + 1) + 1000 * i + e
    import gymnasium as gym

    resets = []

    class Logged(gym.Wrapper):
        def reset(self, *, seed=None, options=None):
            resets.append((int(self.unwrapped.marker), seed))
            return super().reset(seed=seed, options=options)

    config = _config(2, sharing="none")
    before, _ = _run(config, tmp_path / "run")
    from otshare.train import evaluation

    make = evaluation.make_task_env
    monkeypatch.setattr(evaluation, "make_task_env", lambda spec: Logged(make(spec)))
    evaluation.evaluate(before.learners, config, episodes=3)
    assert sorted(resets) == sorted((i, 10**6 * 4 + 1000 * i + e)
                                    for i in range(2) for e in range(3))


def test_the_trainer_builds_its_rule_with_the_run_s_ot_options(tmp_path, monkeypatch):
    # --ot.max-weight must reach the rule the trainer uses: on batches X, X + 2t (own_second) and
    # X + t (shared) the ot weight is D_self / D_share = 2 when max_weight allows it
    built = []
    make = replay.rule_of
    monkeypatch.setattr(replay, "rule_of",
                        lambda *a, **kw: built.append(make(*a, **kw)) or built[-1])
    config = dataclasses.replace(_config(2, sharing="ot"),
                                 ot=sharing_rules.OTConfig(max_weight=3.0))
    _run(config, tmp_path / "run")
    (rule,) = built
    x = np.random.default_rng(0).normal(size=(2, 32, 4)).astype(np.float32)
    t = np.array([0.0, 0.3, 0.0, 0.0], np.float32)
    dec = decide(rule, sharing_rules.rule_inputs(x, x + 2 * t, x + t), np.random.default_rng(1))
    np.testing.assert_allclose(dec.weight, 2.0, rtol=1e-4)


class _CountingRule:
    """A rule with a state: weight 1, and a count, per (receiver, other) pair, of the rounds
    that drew it; it records the state it was handed each round."""

    needs = frozenset()

    def __init__(self):
        self.handed = []

    def init_state(self, n_tasks):
        return (np.zeros((n_tasks, n_tasks), np.int64),)

    def needs_now(self, state, receivers, others):
        return self.needs

    def __call__(self, inputs, state, rng):
        self.handed.append((state[0].copy(), inputs.receiver.copy(), inputs.other.copy()))
        counts = state[0].copy()
        np.add.at(counts, (inputs.receiver, inputs.other), 1)
        k = len(inputs.receiver)
        return ShareDecision(np.ones(k), np.full(k, np.nan), np.full(k, np.nan)), (counts,)


@pytest.mark.parametrize("share_with", ["random", "all"])
def test_a_rule_is_handed_its_initial_state_then_the_state_it_returned(
        share_with, tmp_path, monkeypatch):
    n, rounds = 3, 8
    rule = _CountingRule()
    register(monkeypatch, rule)
    config = dataclasses.replace(_config(n, share_with=share_with),
                                 total_steps=n * (L + rounds - 1))
    _run(config, tmp_path / "run")
    assert len(rule.handed) == rounds
    want = np.zeros((n, n), np.int64)  # the initial state, for the run's n tasks
    for counts, receivers, others in rule.handed:
        np.testing.assert_array_equal(counts, want)
        np.add.at(want, (receivers, others), 1)
    assert want.max() > 1  # some pair counted over several rounds: the check can fail


@pytest.mark.slow
def test_a_run_of_ot_by_partners_resumes_to_the_uninterrupted_rows(tmp_path, read_rows,
                                                                   kill_and_resume):
    # the pairs' running means are in the checkpoint: after a kill at step 10 the run weighs
    # each pair as the uninterrupted run does (without them, the first rounds after the resume
    # would give every receiver's partner weight 1)
    config = TrainConfig(tasks=tasks(3), sharing="ot", seed=4, total_steps=3 * 24,
                         eval_every=5, eval_episodes=1,
                         ot=sharing_rules.OTConfig(normalise="partners"),
                         sac=sac.SACConfig(buffer_size=32, batch_size=B, learning_starts=L))
    train(config, tmp_path / "whole", progress=False)
    kill_and_resume(config, tmp_path / "killed", 10)
    got = read_rows(tmp_path / "killed" / "sharing.csv", timing=False)
    want = read_rows(tmp_path / "whole" / "sharing.csv", timing=False)
    assert len(want) > 3 and got == want
    assert len({r["share_weight"] for r in want}) > 2  # weights vary: the check can fail


# --------------------------------------------------------------------------- mixed share update
def _rows(batch: sac.Batch, count: int) -> sac.Batch:
    return jax.tree.map(lambda x: x[:count], batch)


@pytest.mark.slow
@pytest.mark.parametrize("n, share_with", [(2, "random"), (3, "all")])
def test_mixed_makes_one_update_on_own_and_shared_rows_with_the_rule_weights(
        n, share_with, stub, tmp_path):
    """share_update=mixed: one update per round on B rows, the receiver's own (weight 1) and
    B // (1 + k) of each of its k partners' (the rule's weight): as many updates as none."""
    k = 1 if share_with == "random" else n - 1
    weights = np.linspace(0.2, 0.9, k * n)  # pair p = s * n + i: s-th partner of task i
    rule = stub(weights)
    config = dataclasses.replace(_config(n, share_with=share_with), share_update="mixed")
    before, after = _run(config, tmp_path / "run")
    (_, _, shared), = rule.calls
    buf = after.buffers
    m = B // (1 + k)
    mine = B - k * m
    for i in range(n):
        partners = [int(shared[s * n + i][0, 0]) for s in range(k)]
        assert i not in partners and len(set(partners)) == k
        parts = [_rows(_batch_of(buf, i), mine)] + [_rows(_batch_of(buf, j), m) for j in partners]
        rows = jax.tree.map(lambda *x: np.concatenate(x), *parts)
        w = np.concatenate([np.ones(mine)] + [np.full(m, weights[s * n + i]) for s in range(k)])
        state = _one_task(before.learners, i)
        want, _ = sac.update(state, rows, w.astype(np.float32), jax.random.key(0))
        _assert_same_state(_one_task(after.learners, i), want)
        # the check tells one mixed update from Algorithm 6's self-then-share updates
        separate, _ = sac.update(state, _batch_of(buf, i), np.ones(B, np.float32),
                                 jax.random.key(0))
        assert _differs(want, separate)
