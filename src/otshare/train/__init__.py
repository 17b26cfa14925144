"""Training: the run folder, replay buffers, the round (Algorithm 6), the trainers of replay and
rollout learners, evaluation, the writers of a run's records (docs/architecture.md).

Names are imported on first use (PEP 562), so that :mod:`otshare.train.run_dir` (the run
folder's files, which the sweep runner and the reports read) loads without JAX.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "RunPaths": "otshare.train.run_dir",
    "evaluate": "otshare.train.evaluation",
    "load_policy": "otshare.train.policy",
    "resume": "otshare.train.loop",
    "train": "otshare.train.loop",
}

__all__ = list(_NAMES)


def __getattr__(name: str):
    if name not in _NAMES:
        raise AttributeError(f"module 'otshare.train' has no attribute {name!r}")
    return getattr(importlib.import_module(_NAMES[name]), name)
