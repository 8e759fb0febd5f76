"""Robustness: Monte Carlo campaigns, stability margins, parameter sweeps."""
