"""The studies of the report (INS Monte Carlo, sweeps, hand-held, cart lab, field, calibration, real logs) and their metrics."""
