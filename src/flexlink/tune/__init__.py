"""Tuning the two-stage controller for tip settling time by brute-force simulation (``flexlink tune``)."""
