"""The fused training path: a window of rounds as one compiled program."""
