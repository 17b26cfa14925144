"""Optimal-transport distances between sample sets (thesis Ch. 3.1).

Every function takes NumPy arrays ``x`` (n, d) and ``y`` (m, d), optional weights ``a`` (n,) and
``b`` (m,) (uniform when omitted), validates them (``ValueError`` naming the argument) and returns a
number, or an :class:`OTResult` for the solvers that produce a plan. ``otshare.ot.kernels`` holds
the jittable JAX kernels used inside training steps.
"""

from .dual import dual_wasserstein
from .exact import exact_transport, wasserstein
from .greedy import greedy_coupling
from .result import OTResult
from .sinkhorn import sinkhorn, sinkhorn_divergence
from .sliced import (
    max_sliced_wasserstein,
    random_directions,
    sliced_wasserstein,
    sliced_wasserstein_sorted,
)

__all__ = [
    "OTResult",
    "wasserstein",
    "exact_transport",
    "greedy_coupling",
    "sliced_wasserstein",
    "sliced_wasserstein_sorted",
    "max_sliced_wasserstein",
    "random_directions",
    "sinkhorn",
    "sinkhorn_divergence",
    "dual_wasserstein",
]
