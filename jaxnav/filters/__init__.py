"""Filters: Gaussian (EKF, UKF) now; particle and adaptive filters build on the same core."""
