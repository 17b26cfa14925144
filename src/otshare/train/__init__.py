"""Training: replay buffers, the multi-task loop (Algorithm 6), evaluation and checkpoints."""

from otshare.train.loop import RunPaths, evaluate, resume, train

__all__ = ["RunPaths", "evaluate", "resume", "train"]
