"""The thesis's toy example (Sec. 4.1.1, Figure 4.1, Table 4.1), built exactly.

Three agents walk on an obstacle-free grid for a horizon of 3 steps from the origin:

* agent 1 moves up with probability 0.9 and right with 0.1,
* agent 2 moves right with 0.9 and up with 0.1,
* agent 3 moves down with 0.9 and left with 0.1.

Its state distribution is the visitation of steps 1..3 averaged over time (the origin, step 0, is
not counted): after ``t`` steps of which ``k`` went the minor way the agent is at
``(t - k) * major + k * minor`` with probability ``C(t, k) 0.9^(t-k) 0.1^k``, and each step has
weight 1/3. This reproduces Figure 4.1 exactly (e.g. 0.3 = 0.9/3 one cell above the origin,
0.243 = 0.9^3/3 three cells above).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from math import comb

import numpy as np

from otshare.errors import UserError

from .exact import wasserstein
from .sinkhorn import sinkhorn
from .sliced import sliced_wasserstein

__all__ = [
    "AGENTS",
    "THESIS_TABLE_4_1",
    "ToyRow",
    "agent_distribution",
    "toy_table",
]

UP, DOWN, LEFT, RIGHT = (0, 1), (0, -1), (-1, 0), (1, 0)

# (major move, minor move); the major move has probability 0.9.
AGENTS: dict[int, tuple[tuple[int, int], tuple[int, int]]] = {
    1: (UP, RIGHT),
    2: (RIGHT, UP),
    3: (DOWN, LEFT),
}

COLUMNS = ("WD", "SWD", "Sinkhorn reg=0.1", "Sinkhorn reg=1", "Sinkhorn reg=10")

# Table 4.1 of the thesis, as printed.
THESIS_TABLE_4_1: dict[str, tuple[float, ...]] = {
    "1-2": (3.2, 1.439854379, 3.2172666, 3.214429, 3.2561991),
    "1-3": (4.0, 2.328088798, 3.9999998, 4.0, 4.0),
    "1-1": (0.0, 0.004472817, 0.0103338, 0.62846744, 1.1915964),
}

# Directions for the SWD column: enough that the Monte-Carlo error (about 0.5% of the value at
# 10k directions) is below the thesis's own, so our column is the population SW_1.
TOY_SWD_PROJECTIONS = 20_000
TOY_SEED = 0
# Marginal L1 error at which the toy's Sinkhorn runs stop. At reg=0.1 the self pair (1-1) converges
# slowly (POT's log solver agrees): 1e-8 takes ~1e5 iterations, 1e-9 several times more.
TOY_SINKHORN_TOL = 1e-8


def agent_distribution(
    agent: int, horizon: int = 3, p_major: float = 0.9
) -> tuple[np.ndarray, np.ndarray]:
    """Cells (k, 2) and probabilities (k,) of an agent's time-averaged state distribution.

    >>> cells, probs = agent_distribution(1)
    >>> round(float(probs[np.all(cells == [0, 1], axis=1)][0]), 4)  # one cell above the origin
    0.3
    """
    if agent not in AGENTS:
        raise UserError(f"agent must be one of {sorted(AGENTS)}, got {agent!r}")
    major, minor = (np.array(v) for v in AGENTS[agent])
    mass: dict[tuple[int, int], float] = {}
    for t in range(1, horizon + 1):
        for k in range(t + 1):
            cell = tuple(int(c) for c in (t - k) * major + k * minor)
            prob = comb(t, k) * p_major ** (t - k) * (1 - p_major) ** k / horizon
            mass[cell] = mass.get(cell, 0.0) + prob
    cells = np.array(sorted(mass), dtype=np.float64)
    probs = np.array([mass[tuple(int(v) for v in c)] for c in cells])
    return cells, probs


@dataclass(frozen=True)
class ToyRow:
    """One row of Table 4.1: our values, the thesis's, and the relative differences."""

    pair: str
    ours: dict[str, float]
    thesis: dict[str, float]
    relative_difference: dict[str, float | None]  # (ours - thesis) / |thesis|; None if thesis is 0
    converged: dict[str, bool]

    def as_dict(self) -> dict:
        return asdict(self)


def _relative(ours: float, thesis: float) -> float | None:
    return None if thesis == 0 else (ours - thesis) / abs(thesis)


def toy_table(
    n_projections: int = TOY_SWD_PROJECTIONS, seed: int = TOY_SEED
) -> list[ToyRow]:
    """Compute Table 4.1 (agent pairs 1-2, 1-3, 1-1) with the definitions the thesis used.

    WD is exact :math:`W_1` with the Manhattan (``cityblock``) cost; SWD is :math:`SW_1` with
    Euclidean projections of the cell coordinates; Sinkhorn is :math:`\\langle P, M\\rangle` of the
    entropic plan with :math:`K = e^{-M/reg}` and the Manhattan cost.
    """
    rows = []
    x, a = agent_distribution(1)
    for pair, other in (("1-2", 2), ("1-3", 3), ("1-1", 1)):
        y, b = agent_distribution(other)
        values = {
            "WD": wasserstein(x, y, a, b, metric="cityblock"),
            "SWD": sliced_wasserstein(x, y, a, b, n_projections=n_projections, seed=seed),
        }
        converged = {"WD": True, "SWD": True}
        for reg in (0.1, 1, 10):
            res = sinkhorn(x, y, a, b, reg=reg, metric="cityblock", tol=TOY_SINKHORN_TOL)
            values[f"Sinkhorn reg={reg:g}"] = res.value
            converged[f"Sinkhorn reg={reg:g}"] = res.converged
        thesis = dict(zip(COLUMNS, THESIS_TABLE_4_1[pair]))
        rel = {c: _relative(values[c], thesis[c]) for c in COLUMNS}
        rows.append(ToyRow(pair, values, thesis, rel, converged))
    return rows
