"""The thesis toy example: Figure 4.1 exactly, and Table 4.1."""

import pytest

from otshare.ot.toy import THESIS_TABLE_4_1, agent_distribution, toy_table

# Figure 4.1 as printed (rounded to the digits shown), cell (x, y) -> probability.
FIG_4_1_AGENT_1 = {
    (0, 1): 0.3, (0, 2): 0.27, (0, 3): 0.243, (1, 1): 0.06, (1, 2): 0.081, (2, 1): 0.009,
    (1, 0): 0.0333, (2, 0): 0.0033, (3, 0): 0.0003,
}


def test_agent_1_matches_figure_4_1():
    cells, probs = agent_distribution(1)
    got = {tuple(int(v) for v in c): p for c, p in zip(cells, probs)}
    assert set(got) == set(FIG_4_1_AGENT_1)
    for cell, p in FIG_4_1_AGENT_1.items():
        assert got[cell] == pytest.approx(p, abs=5e-5)
    assert probs.sum() == pytest.approx(1.0, abs=1e-15)


def test_agents_2_and_3_are_reflections_of_agent_1():
    c1, p1 = agent_distribution(1)
    c2, p2 = agent_distribution(2)
    c3, p3 = agent_distribution(3)
    d1 = {tuple(c): p for c, p in zip(c1, p1)}
    assert {(c[1], c[0]): p for c, p in zip(c2, p2)} == pytest.approx(d1)
    assert {(-c[0], -c[1]): p for c, p in zip(c3, p3)} == pytest.approx(d1)


def test_table_4_1_reproduces_where_the_definitions_pin_the_value():
    rows = {r.pair: r for r in toy_table(n_projections=20_000)}
    # WD is an exact LP value: equal to the thesis's to the digits printed.
    assert rows["1-2"].ours["WD"] == pytest.approx(3.2, abs=1e-12)
    assert rows["1-3"].ours["WD"] == pytest.approx(4.0, abs=1e-12)
    assert rows["1-1"].ours["WD"] == pytest.approx(0.0, abs=1e-12)
    # 1-3: every coupling costs E t1 + E t3 = 4 (the Manhattan cost separates), at any reg.
    for col in ("Sinkhorn reg=0.1", "Sinkhorn reg=1", "Sinkhorn reg=10"):
        assert rows["1-3"].ours[col] == pytest.approx(4.0, abs=1e-9)
    # SWD (Monte Carlo in the thesis too) and Sinkhorn reg 1 and 10: within 1% of the thesis.
    for pair in ("1-2", "1-3"):
        for col in ("SWD", "Sinkhorn reg=1", "Sinkhorn reg=10"):
            thesis = dict(zip(rows[pair].thesis, THESIS_TABLE_4_1[pair]))[col]
            assert rows[pair].ours[col] == pytest.approx(thesis, rel=1e-2), (pair, col)
    assert all(all(r.converged.values()) for r in rows.values())


def test_self_pair_is_zero_for_exact_identical_inputs():
    # The thesis prints 0.0045 (SWD) and 0.0103 (Sinkhorn reg 0.1) for 1-1; identical exact
    # distributions give 0 and ~8.9e-5 (POT's log solver agrees); see docs/ot.md.
    rows = {r.pair: r for r in toy_table(n_projections=100)}
    assert rows["1-1"].ours["SWD"] == 0.0
    assert 0 < rows["1-1"].ours["Sinkhorn reg=0.1"] < 1e-3
