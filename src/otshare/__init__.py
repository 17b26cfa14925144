"""otshare: multi-task RL with experience sharing weighted by optimal-transport distances."""

__version__ = "0.1.0"
