"""The agree rule: a shared row counts iff the receiver's TD error on it is within the quantile
of its TD errors on its own batch. Hand-computed weights, and batches where the right weight is
known: a receiver that has learnt its rows' values keeps copies of its own rows and refuses the
same steps with another task's reward."""

import gymnasium as gym
import jax
import numpy as np
import pytest

from otshare.agents import sac
from otshare.agents.networks import spec_from_spaces
from otshare.errors import UserError
from otshare.sharing import AgreeConfig, decide, make_rule, rule_inputs
from otshare.sharing.agree import agree_weight

SPEC = spec_from_spaces(gym.spaces.Box(0, 255, (7, 7, 3), np.uint8), gym.spaces.Discrete(3))
B = 64


def test_the_weight_by_hand_keeps_a_row_equal_to_the_threshold():
    own = np.array([[0.1, -0.2, 0.3, -0.4, 0.5]])  # |own| quantiles: 0.5 at q=1, 0.3 at 0.5
    shared = np.array([[0.5, -0.5, 0.51, 0.3, -0.31, 0.0]])
    assert agree_weight(own, shared, 1.0).tolist() == [[1, 1, 0, 1, 1, 1]]
    assert agree_weight(own, shared, 0.5).tolist() == [[0, 0, 0, 1, 0, 1]]
    # the linear quantile between order statistics: q = 0.25 of 0.1..0.5 is 0.2
    assert agree_weight(own, np.array([[0.2, 0.2001]]), 0.25).tolist() == [[1, 0]]


def test_each_pair_has_its_own_threshold():
    own = np.array([[0.1, 0.1], [1.0, 1.0]])
    shared = np.array([[0.5, 0.05], [0.5, 2.0]])
    assert agree_weight(own, shared, 0.9).tolist() == [[0, 1], [1, 0]]


def test_the_rule_reads_its_quantile_and_needs_td_errors():
    rule = make_rule("agree", AgreeConfig(quantile=0.0))
    assert rule.needs == frozenset({"td_errors"})
    x = np.zeros((1, 3, 1), np.float32)
    inputs = rule_inputs(x, x, x, td_own=np.array([[0.2, 0.4, 0.6]]),
                         td_shared=np.array([[0.2, 0.21, -0.1]]))
    got = decide(rule, inputs, np.random.default_rng(0))
    assert got.weight.tolist() == [[1, 0, 1]]  # q = 0: within the smallest own |error|
    assert np.isnan(got.d_self).all() and np.isnan(got.d_share).all()


def test_a_quantile_outside_0_1_is_refused_with_its_range():
    with pytest.raises(UserError, match=r"agree quantile must be in \[0, 1\]"):
        AgreeConfig(quantile=1.5)


def _rows(seed: int) -> sac.Batch:
    """``B`` steps that end the episode unrewarded (a trap of the receiver's room)."""
    rng = np.random.default_rng(seed)
    obs = rng.integers(0, 11, (B, 7, 7, 3)).astype(np.uint8)
    return sac.Batch(obs=obs, action=rng.integers(0, 3, B).astype(np.int32),
                     reward=np.zeros(B, np.float32), next_obs=obs.copy(),
                     terminated=np.ones(B, np.float32))


@pytest.fixture(scope="module")
def learnt():
    """A receiver whose critic has learnt the value (0) of its own rows, and those rows."""
    config = sac.SACConfig(hidden_sizes=(32,), batch_size=B, q_lr=1e-3)
    state = sac.init(jax.random.key(0), SPEC, config)
    rows = _rows(0)
    update = jax.jit(sac.update)
    for s in range(300):
        state, _ = update(state, rows, np.ones(B, np.float32), jax.random.key(s))
    return state, rows


def test_copies_of_the_receivers_own_rows_pass_and_the_same_steps_rewarded_do_not(learnt):
    state, rows = learnt
    td_own = np.asarray(sac.td_errors(state, rows))
    assert np.abs(td_own).max() < 0.2  # it has learnt them
    # the other task's rows: the first half the receiver's own steps again, the second half
    # the same steps ending rewarded (another task's goal where the receiver's room has a trap)
    reward = np.where(np.arange(B) < B // 2, 0.0, 1.0).astype(np.float32)
    shared = rows._replace(reward=reward)
    td_shared = np.asarray(sac.td_errors(state, shared))
    rule = make_rule("agree", AgreeConfig(quantile=0.9))
    x = np.zeros((1, B, 1), np.float32)
    weight = decide(rule, rule_inputs(x, x, x, td_own=td_own[None], td_shared=td_shared[None]),
                    np.random.default_rng(0)).weight[0]
    assert weight[B // 2:].sum() == 0  # every contradicting row refused
    # a copy of the own batch keeps exactly the rows within the own quantile
    copy = agree_weight(td_own[None], td_own[None], 0.9)[0]
    np.testing.assert_array_equal(weight[:B // 2], copy[:B // 2])
    # the linear 0.9-quantile of 64 errors lies at or above the 57th smallest: a whole copy
    # keeps at least 57 rows (more where errors tie at the threshold)
    assert copy.sum() >= 57
