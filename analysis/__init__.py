"""Batch evaluation and plots."""
