"""The rules' JAX forms (``RuleEntry.fused``) against their NumPy rules, under jit and vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from otshare.config import TrainConfig
from otshare.ot.batched import batch_sliced, batch_sliced_jax
from otshare.sharing import (
    RULES,
    CDSConfig,
    FusedRule,
    OTConfig,
    RuleInputs,
    decide,
    make_rule,
)
from otshare.sharing import rule_inputs as make_inputs
from otshare.sharing.ot import OTRule, ot_fused, ot_weight, ot_weight_jax

GROUPS = [0, 0, 1, 1]
RECEIVER, OTHER = [0, 1, 2, 3], [1, 2, 3, 0]  # same group, across, same, across
FUSED = sorted(name for name, entry in RULES.items() if entry.fused is not None)


def _inputs(f: int, seed: int = 0, p: int = 4, b: int = 64) -> RuleInputs:
    """P pairs of random float32 batches (the shared ones moved further pair by pair) and
    Q-values without ties."""
    rng = np.random.default_rng(seed)
    own, second, shared = rng.normal(size=(3, p, b, f)).astype(np.float32)
    shared += np.linspace(0.0, 1.5, p, dtype=np.float32)[:, None, None]
    q_own, q_shared = rng.normal(size=(2, p, b)).astype(np.float32)
    return make_inputs(own, second, shared, RECEIVER[:p], OTHER[:p], q_own, q_shared, GROUPS)


def _jax(inputs: RuleInputs) -> RuleInputs:
    return RuleInputs(*(None if x is None else jnp.asarray(x) for x in inputs))


def _fused(name: str, options=None) -> FusedRule:
    entry = RULES[name]
    return entry.fused(entry.options(TrainConfig()) if options is None else options)


def _run(fused: FusedRule, inputs: RuleInputs, seed: int = 0):
    return jax.jit(fused.decide)(_jax(inputs), jax.random.PRNGKey(seed))


@pytest.mark.parametrize("name", FUSED)
def test_every_fused_form_reads_only_what_the_fused_path_computes_and_as_its_rule(name):
    options = RULES[name].options(TrainConfig())
    fused, rule = _fused(name), make_rule(name, options)
    assert isinstance(fused, FusedRule)
    assert fused.needs <= {"features", "q_values"} and fused.needs == rule.needs
    assert "features" not in fused.needs or fused.features == rule.features


def test_the_rules_with_a_fused_form():
    assert FUSED == ["cds", "full", "none", "oracle", "ot"]
    assert RULES["align"].fused is None


@pytest.mark.parametrize("f", [147, 2])
@pytest.mark.parametrize("name", ["none", "full", "oracle"])
def test_constant_and_oracle_fused_equal_their_rule_exactly(name, f):
    inputs = _inputs(f)
    want = decide(make_rule(name), inputs, np.random.default_rng(0))
    got = _run(_fused(name), inputs)
    assert got.weight.dtype == jnp.float32 and got.weight.shape == (4,)
    np.testing.assert_array_equal(np.asarray(got.weight), want.weight)
    assert np.isnan(np.asarray(got.d_self)).all() and np.isnan(np.asarray(got.d_share)).all()
    assert got.d_self.shape == got.d_share.shape == (4,) and got.measured is None


def test_oracle_fused_is_one_within_a_group_and_zero_across():
    np.testing.assert_array_equal(np.asarray(_run(_fused("oracle"), _inputs(2)).weight),
                                  [1, 0, 1, 0])


@pytest.mark.parametrize("f", [147, 2])
@pytest.mark.parametrize("quantile", [0.0, 0.25, 0.5, 0.9, 1.0])
def test_cds_fused_equals_the_rule_exactly_on_values_without_ties(quantile, f):
    inputs = _inputs(f, seed=3)
    options = CDSConfig(quantile=quantile)
    want = decide(make_rule("cds", options), inputs, np.random.default_rng(0))
    got = _run(_fused("cds", options), inputs)
    assert got.weight.dtype == jnp.float32 and got.weight.shape == (4, 64)
    np.testing.assert_array_equal(np.asarray(got.weight), want.weight)
    assert 0 < want.weight.sum() or quantile == 1.0
    assert np.isnan(np.asarray(got.d_share)).all()


@pytest.mark.parametrize("quantile, kept", [(0.0, 64), (1.0, 1)])
def test_cds_fused_keeps_a_shared_value_equal_to_the_threshold(quantile, kept):
    inputs = _inputs(2)
    inputs = inputs._replace(q_shared=inputs.q_own)  # every threshold is one of the values
    options = CDSConfig(quantile=quantile)
    want = decide(make_rule("cds", options), inputs, np.random.default_rng(0))
    got = np.asarray(_run(_fused("cds", options), inputs).weight)
    np.testing.assert_array_equal(got, want.weight)
    np.testing.assert_array_equal(got.sum(axis=1), [kept] * 4)


@pytest.mark.parametrize("f", [147, 2])
def test_batch_sliced_jax_equals_batch_sliced_with_the_same_directions(f):
    inputs = _inputs(f)
    g = np.random.default_rng(5).standard_normal((f, 50)).astype(np.float32)
    norms = np.linalg.norm(g, axis=0)
    want = batch_sliced(inputs.own, inputs.own_second, inputs.shared, g, norms)
    got = jax.jit(batch_sliced_jax)(*_jax(inputs)[2:5], jnp.asarray(g), jnp.asarray(norms))
    for w, d in zip(want, got):
        assert d.dtype == jnp.float32 and d.shape == (4,)
        np.testing.assert_allclose(np.asarray(d), w, rtol=1e-5)
    assert np.all(np.diff(want[1]) > 0)  # the pairs moved further are further


def test_ot_weight_jax_equals_ot_weight():
    d_self = np.array([0.0, 1.0, 2.0, 3.0, 0.0, 0.5], np.float32)
    d_share = np.array([1.0, 2.0, 1.0, 0.0, 0.0, 0.25], np.float32)
    for max_weight in (1.0, 0.8, 2.5):
        got = ot_weight_jax(jnp.asarray(d_self), jnp.asarray(d_share), max_weight)
        assert got.dtype == jnp.float32
        np.testing.assert_allclose(np.asarray(got), ot_weight(d_self, d_share, max_weight),
                                   rtol=1e-6)


def _ot_cases(f: int) -> RuleInputs:
    """Shared batch: the own batch (D_share 0), near it (weight clipped), from the own
    distribution, far from it (weight small)."""
    inputs = _inputs(f, seed=7)
    rng = np.random.default_rng(8)
    own, shared = inputs.own, inputs.shared.copy()
    shared[0] = own[0]
    shared[1] = own[1] + 1e-3 * rng.normal(size=own[1].shape).astype(np.float32)
    shared[2] = rng.normal(size=own[2].shape).astype(np.float32)
    shared[3] = own[3] + 3.0
    return inputs._replace(shared=shared)


@pytest.mark.parametrize("f", [147, 2])
@pytest.mark.parametrize("max_weight", [1.0, 0.8])
def test_ot_fused_weight_is_ot_weight_of_its_distances(max_weight, f):
    got = _run(ot_fused(OTConfig(max_weight=max_weight)), _ot_cases(f), seed=2)
    d_self, d_share = np.asarray(got.d_self), np.asarray(got.d_share)
    assert got.weight.dtype == d_self.dtype == jnp.float32 and got.measured is None
    np.testing.assert_allclose(np.asarray(got.weight), ot_weight(d_self, d_share, max_weight),
                               rtol=1e-6)
    assert d_share[0] == 0 and d_self[1] > max_weight * d_share[1] and d_share[3] > d_self[3]


@pytest.mark.parametrize("f", [147, 2])
def test_ot_fused_directions_are_uniform_on_the_sphere_as_the_rule_s(f):
    # mean D_share over many draws of the directions, of batches whose difference is far from
    # isotropic: the fused rule's keys and the NumPy rule's seeds agree within the noise
    n = 800
    rng = np.random.default_rng(11)
    scale = np.geomspace(0.1, 3.0, f).astype(np.float32)
    own = (rng.normal(size=(1, 64, f)) * scale).astype(np.float32)
    shared = (rng.normal(size=(1, 64, f)) * scale[::-1]).astype(np.float32)
    shared[..., 0] += 2.0
    inputs = make_inputs(own, own, shared)
    rule = OTRule(OTConfig())
    host = np.array([rule(inputs, None, np.random.default_rng(s))[0].d_share[0]
                     for s in range(n)])
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    draw = jax.jit(jax.vmap(ot_fused(OTConfig()).decide, in_axes=(None, 0)))
    fused = np.asarray(draw(_jax(inputs), keys).d_share[:, 0], np.float64)
    se = np.sqrt(host.var() / n + fused.var() / n)
    assert abs(host.mean() - fused.mean()) < 4 * se
    assert fused.std() > 0  # each key draws other directions


def test_ot_fused_reads_the_features_of_its_config():
    fused = ot_fused(OTConfig(features="position"))
    assert fused.needs == {"features"} and fused.features == "position"


@pytest.mark.parametrize("options", [OTConfig(distance="exact"), OTConfig(distance="max_sliced"),
                                     OTConfig(distance="sinkhorn"),
                                     OTConfig(normalise="partners"),
                                     OTConfig(direction_pool=100)])
def test_ot_options_that_need_the_host_have_no_fused_form(options):
    assert RULES["ot"].fused(options) is None


@pytest.mark.parametrize("name", FUSED)
def test_a_fused_decision_vmaps_over_a_leading_seed_axis(name):
    seeds = 3
    each = [_inputs(147, seed=s) for s in range(seeds)]
    stacked = RuleInputs(*(None if x[0] is None else jnp.stack([jnp.asarray(v) for v in x])
                           for x in zip(*each)))
    keys = jax.random.split(jax.random.PRNGKey(4), seeds)
    fused = _fused(name)
    got = jax.jit(jax.vmap(fused.decide))(stacked, keys)
    assert got.weight.shape[:2] == (seeds, 4) and got.d_share.shape == (seeds, 4)
    one = jax.jit(fused.decide)
    for s in range(seeds):
        want = one(_jax(each[s]), keys[s])
        for g, w in zip(got[:3], want[:3]):
            np.testing.assert_allclose(np.asarray(g[s]), np.asarray(w), rtol=1e-6)
