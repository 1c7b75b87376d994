"""Simulation: truth trajectories, error-free IMU increments, scenarios of the report."""
