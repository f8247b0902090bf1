"""Scoring a dataset and the next best poses of an adaptive session."""
