"""Readers for real logs (RTKLIB ``.pos`` and ``.tag`` files, delimited IMU and GNSS text) and
writers for solutions (CSV, RTKLIB ``.pos``, GeoJSON, KML: :mod:`jaxnav.io.writers`).

Every reader validates as it parses (field counts, numbers, finiteness, strictly increasing
time) and raises :class:`DataError` naming the file, line and problem; records are dropped only
where the caller asks (``skip_first``/``skip_last``, ``qualities``), and each container's
``summary`` lists them.
"""

from .containers import Fixes, ImuLog
from .csv import ACCEL_UNITS, GYRO_UNITS, RTKLIB_EXPLORER_IMU, TIME_UNITS, read_fixes_csv, read_imu_csv
from .errors import DataError, ReadSummary
from .rtklib import TimeTag, read_pos, read_tag
from .writers import write_csv, write_geojson, write_kml, write_pos

__all__ = ["ACCEL_UNITS", "DataError", "Fixes", "GYRO_UNITS", "ImuLog", "RTKLIB_EXPLORER_IMU", "ReadSummary",
           "TIME_UNITS", "TimeTag", "read_fixes_csv", "read_imu_csv", "read_pos", "read_tag", "write_csv",
           "write_geojson", "write_kml", "write_pos"]
