"""The cds and oracle rules on hand-built inputs."""

import numpy as np
import pytest

from otshare.sharing import make_rule
from otshare.sharing.rules import CDSConfig, cds_weight, rule_inputs

EMPTY = np.zeros((3, 0, 0), np.float32)


def test_cds_keeps_the_samples_at_or_above_the_quantile_of_own_q():
    q_own = np.array([[0.0, 1.0, 2.0, 3.0, 4.0],     # median 2
                      [10.0, 10.0, 10.0, 10.0, 10.0],  # every quantile 10
                      [-4.0, -3.0, -2.0, -1.0, 0.0]])  # median -2
    q_shared = np.array([[1.9, 2.0, 2.1, 5.0, -1.0],
                         [9.9, 10.0, 10.1, 0.0, 11.0],
                         [-2.5, -2.0, 0.0, -3.0, 7.0]])
    rule = make_rule("cds", cds=CDSConfig(quantile=0.5))
    dec = rule(rule_inputs(EMPTY, EMPTY, EMPTY, q_own=q_own, q_shared=q_shared),
               np.random.default_rng(0))
    np.testing.assert_array_equal(dec.weight, [[0, 1, 1, 1, 0], [0, 1, 1, 0, 1], [0, 1, 1, 0, 1]])
    assert rule.needs == {"q_values"} and np.isnan(dec.d_self).all()


@pytest.mark.parametrize("quantile, kept", [(0.0, 5), (0.25, 4), (0.75, 2), (1.0, 1)])
def test_cds_quantile_sets_how_much_is_kept(quantile, kept):
    q_own = np.array([[0.0, 1.0, 2.0, 3.0, 4.0]])  # quantiles 0, 1, 3, 4
    q_shared = np.array([[0.0, 1.0, 2.0, 3.0, 4.0]])
    assert cds_weight(q_own, q_shared, quantile).sum() == kept


def test_cds_quantile_interpolates_between_order_statistics():
    # 4 values: the 0.5-quantile is 1.5, between 1 and 2
    w = cds_weight(np.array([[0.0, 1.0, 2.0, 3.0]]), np.array([[1.49, 1.5, 1.51, 1.0]]), 0.5)
    np.testing.assert_array_equal(w, [[0, 1, 1, 0]])


def test_cds_config_range():
    with pytest.raises(ValueError, match="quantile"):
        CDSConfig(quantile=1.5)


def test_oracle_is_one_within_a_group_and_zero_across():
    groups = np.array([0, 1, 0, 1])
    receiver = np.array([0, 1, 2, 3, 0, 1])
    other = np.array([2, 3, 1, 0, 1, 3])
    x = np.zeros((6, 0, 0), np.float32)
    rule = make_rule("oracle")
    dec = rule(rule_inputs(x, x, x, receiver, other, groups=groups), np.random.default_rng(0))
    np.testing.assert_array_equal(dec.weight, [1, 1, 0, 0, 0, 1])
    assert rule.needs == frozenset()


def test_a_rule_must_declare_what_it_needs(monkeypatch):
    from otshare.sharing import rules

    monkeypatch.setitem(rules.RULES, "bad", lambda options: (lambda inputs, rng: None))
    with pytest.raises(ValueError, match="declare needs"):
        make_rule("bad")


def _batches(rng, shift):
    return rng.normal(shift, 1.0, size=(256, 6)).astype(np.float32)


def test_ot_by_partners_gives_the_nearest_partner_full_weight_and_the_far_one_less():
    # receiver 0; partner 1 draws from the receiver's own distribution, partner 2 from one
    # shifted by 4 standard deviations; the thesis weight of 2 is small, of 1 near 1
    from otshare.sharing.rules import OTConfig

    rng = np.random.default_rng(0)
    own, second = _batches(rng, 0.0), _batches(rng, 0.0)
    near, far = _batches(rng, 0.0), _batches(rng, 4.0)
    feats = dict(own=np.stack([own, own]), own_second=np.stack([second, second]),
                 shared=np.stack([near, far]), receiver=[0, 0], other=[1, 2])
    thesis = make_rule("ot")(rule_inputs(**feats), np.random.default_rng(1))
    rule = make_rule("ot", ot=OTConfig(normalise="partners"))
    assert rule.needs == {"features", "history"}
    # no history yet: each weight is measured against itself
    first = rule(rule_inputs(**feats, history=np.full((3, 3), np.nan)), np.random.default_rng(1))
    np.testing.assert_allclose(first.weight, [1.0, 1.0])
    np.testing.assert_allclose(first.measured, thesis.weight)  # what the trainer folds
    # with partner 1's mean near 1 on record, partner 2 keeps its thesis weight, scaled by it
    history = np.full((3, 3), np.nan)
    history[0, 1], history[0, 2] = thesis.weight
    later = rule(rule_inputs(**feats, history=history), np.random.default_rng(1))
    assert thesis.weight[0] > 0.8 and thesis.weight[1] < 0.3
    np.testing.assert_allclose(later.weight, [1.0, thesis.weight[1] / thesis.weight[0]])
    # another receiver's record does not count
    other_row = np.full((3, 3), np.nan)
    other_row[1, 0] = 5.0
    alone = rule(rule_inputs(**feats, history=other_row), np.random.default_rng(1))
    np.testing.assert_allclose(alone.weight, [1.0, 1.0])


def test_ot_without_normalise_is_the_thesis_weight_and_needs_no_history():
    rule = make_rule("ot")
    assert rule.needs == {"features"}
    rng = np.random.default_rng(0)
    own, second, far = _batches(rng, 0.0), _batches(rng, 0.0), _batches(rng, 4.0)
    dec = rule(rule_inputs(own=own[None], own_second=second[None], shared=far[None]),
               np.random.default_rng(1))
    assert dec.measured is None
    np.testing.assert_allclose(dec.weight, np.clip(dec.d_self / dec.d_share, 0, 1))
