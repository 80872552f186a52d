"""Plotting helpers shared by the figures, and the ``flexlink plot`` command (run and experiment logs)."""
