"""IMU self-calibration: multi-position static calibration by nonlinear least squares, with
its observability report (report §4.5)."""

from .attitude_subsets import AttitudeChoice, select_attitudes
from .multi_position import (PARAMETERS, SUBSETS, TriadCalibration, calibrate_imu, calibrate_triad, grade_sigmas,
                             static_means, table_reference)

__all__ = ["AttitudeChoice", "PARAMETERS", "SUBSETS", "TriadCalibration", "calibrate_imu", "calibrate_triad", "grade_sigmas", "static_means",
           "select_attitudes", "table_reference"]
