"""The rules on hand-built inputs, and the registry every part reads them from."""

import dataclasses

import numpy as np
import pytest

from otshare.config import TrainConfig
from otshare.sharing import NEEDS, RULES, CDSConfig, OTConfig, decide, make_rule, rule_inputs
from otshare.sharing.cds import cds_weight
from otshare.sharing.ot import PairHistory

EMPTY = np.zeros((3, 0, 0), np.float32)


def test_cds_keeps_the_samples_at_or_above_the_quantile_of_own_q():
    q_own = np.array([[0.0, 1.0, 2.0, 3.0, 4.0],     # median 2
                      [10.0, 10.0, 10.0, 10.0, 10.0],  # every quantile 10
                      [-4.0, -3.0, -2.0, -1.0, 0.0]])  # median -2
    q_shared = np.array([[1.9, 2.0, 2.1, 5.0, -1.0],
                         [9.9, 10.0, 10.1, 0.0, 11.0],
                         [-2.5, -2.0, 0.0, -3.0, 7.0]])
    rule = make_rule("cds", CDSConfig(quantile=0.5))
    dec = decide(rule, rule_inputs(EMPTY, EMPTY, EMPTY, q_own=q_own, q_shared=q_shared),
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
    dec = decide(rule, rule_inputs(x, x, x, receiver, other, groups=groups),
                 np.random.default_rng(0))
    np.testing.assert_array_equal(dec.weight, [1, 1, 0, 0, 0, 1])
    assert rule.needs == frozenset()


def test_a_rule_must_declare_what_it_needs(monkeypatch):
    entry = dataclasses.replace(RULES["full"], name="bad", make=lambda options: (lambda *a: None))
    monkeypatch.setitem(RULES, "bad", entry)
    with pytest.raises(ValueError, match="declare needs"):
        make_rule("bad")


@pytest.mark.parametrize("name", sorted(RULES))
def test_every_registered_rule_is_made_from_its_config_options_and_keeps_the_protocol(name):
    entry = RULES[name]
    assert entry.name == name and entry.summary
    options = entry.options(TrainConfig())
    if entry.options_field is not None:  # the options dataclass lives in the TrainConfig field
        assert dataclasses.is_dataclass(options)
    rule = make_rule(name, options)
    assert rule.needs <= NEEDS
    state = rule.init_state(3)
    assert rule.needs_now(state, np.array([0, 1, 2]), np.array([1, 2, 0])) <= rule.needs


def test_a_rule_s_check_refuses_a_config_it_cannot_train():
    with pytest.raises(ValueError, match="needs declared groups"):
        TrainConfig(tasks=("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"), sharing="oracle")


def _batches(rng, shift):
    return rng.normal(shift, 1.0, size=(256, 6)).astype(np.float32)


def test_ot_by_partners_gives_the_nearest_partner_full_weight_and_the_far_one_less():
    # receiver 0; partner 1 draws from the receiver's own distribution, partner 2 from one
    # shifted by 4 standard deviations; the thesis weight of 2 is small, of 1 near 1
    rng = np.random.default_rng(0)
    own, second = _batches(rng, 0.0), _batches(rng, 0.0)
    near, far = _batches(rng, 0.0), _batches(rng, 4.0)
    feats = dict(own=np.stack([own, own]), own_second=np.stack([second, second]),
                 shared=np.stack([near, far]), receiver=[0, 0], other=[1, 2])
    inputs = rule_inputs(**feats)
    thesis = decide(make_rule("ot"), inputs, np.random.default_rng(1))
    rule = make_rule("ot", OTConfig(normalise="partners"))
    assert rule.needs == {"features"}

    def history(mean):
        return PairHistory(mean, np.where(np.isnan(mean), 0, 1))

    # no history yet: each weight is measured against itself
    start = rule.init_state(3)
    first, after = rule(inputs, start, np.random.default_rng(1))
    np.testing.assert_allclose(first.weight, [1.0, 1.0])
    np.testing.assert_allclose(first.measured, thesis.weight)
    # the state it returns holds this round's thesis weights; the one it was given is unchanged
    np.testing.assert_allclose(after.mean[0, 1:], thesis.weight)
    assert np.isnan(start.mean).all() and (start.count == 0).all()
    # with partner 1's mean near 1 on record, partner 2 keeps its thesis weight, scaled by it
    mean = np.full((3, 3), np.nan)
    mean[0, 1], mean[0, 2] = thesis.weight
    later, _ = rule(inputs, history(mean), np.random.default_rng(1))
    assert thesis.weight[0] > 0.8 and thesis.weight[1] < 0.3
    np.testing.assert_allclose(later.weight, [1.0, thesis.weight[1] / thesis.weight[0]])
    # another receiver's record does not count
    other_row = np.full((3, 3), np.nan)
    other_row[1, 0] = 5.0
    alone, _ = rule(inputs, history(other_row), np.random.default_rng(1))
    np.testing.assert_allclose(alone.weight, [1.0, 1.0])


def test_ot_without_normalise_is_the_thesis_weight_and_keeps_no_state():
    rule = make_rule("ot")
    assert rule.needs == {"features"} and rule.init_state(2) is None
    rng = np.random.default_rng(0)
    own, second, far = _batches(rng, 0.0), _batches(rng, 0.0), _batches(rng, 4.0)
    dec = decide(rule, rule_inputs(own=own[None], own_second=second[None], shared=far[None]),
                 np.random.default_rng(1))
    assert dec.measured is None
    np.testing.assert_allclose(dec.weight, np.clip(dec.d_self / dec.d_share, 0, 1))


def test_the_architecture_page_s_example_rule_trains_as_one_module_and_one_registry_line(
        tmp_path, monkeypatch):
    # the page's code block, run as the module it says to write; its entry registered as the
    # page's one line does; then a run with it: nothing else of otshare names the rule
    import re
    import types
    from pathlib import Path

    from otshare.agents.config import SACConfig
    from otshare.train import train
    from otshare.train.run_dir import read_rows

    page = (Path(__file__).parents[2] / "docs" / "architecture.md").read_text()
    (code,) = re.findall(r"```python\n# otshare/sharing/even.py\n(.*?)```", page, re.S)
    module = types.ModuleType("otshare.sharing.even")
    exec(compile(code, "otshare/sharing/even.py", "exec"), module.__dict__)
    monkeypatch.setitem(RULES, "even", module.EVEN)
    tasks = ("OTShare/EmptyRoom-TopLeft-v0", "OTShare/EmptyRoom-TopRight-v0",
             "OTShare/EmptyRoom-BottomRight-v0")
    config = TrainConfig(tasks=tasks, sharing="even", share_with="all", total_steps=3 * 60,
                         eval_every=30, eval_episodes=1,
                         sac=SACConfig(buffer_size=64, batch_size=8, learning_starts=20))
    train(config, tmp_path / "run", progress=False)
    rows = read_rows(tmp_path / "run" / "sharing.csv")
    assert rows and {(r["other"], float(r["share_weight"])) for r in rows} == {
        (tasks[0], 1.0), (tasks[1], 0.0), (tasks[2], 1.0)}
