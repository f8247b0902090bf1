"""Synthetic data: a known true robot measured with the setup's noise model, and Monte Carlo sessions."""
