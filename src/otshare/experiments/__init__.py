"""The thesis's experiments as named presets (and, later, the runner and report)."""
