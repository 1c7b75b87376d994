"""Scenario runners and metrics."""
