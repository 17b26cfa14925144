"""Training: replay buffers, the multi-task loop (Algorithm 6), evaluation and checkpoints."""

from otshare.train.loop import RunPaths, evaluate, resume, train
from otshare.train.policy import load_policy

__all__ = ["RunPaths", "evaluate", "load_policy", "resume", "train"]
