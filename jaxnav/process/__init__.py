"""Processing a user's own logs: IMU and GNSS files in, a navigation solution out.

:func:`read_logs` reads the files as a :class:`ProcessConfig` describes them, :func:`process`
aligns (:mod:`~jaxnav.process.align`, for every IMU grade), lays the log out for the filters
(:mod:`~jaxnav.process.layout`), filters and smooths, and returns each :class:`Solution` with
the scores at any withheld fixes; :mod:`jaxnav.io.writers` writes them as CSV, RTKLIB
``.pos``, GeoJSON and KML. The ``jaxnav process`` command does all of it.
"""

from .align import Alignment, align
from .config import GnssFormat, ImuFormat, ProcessConfig, dumps, load_config, save_config
from .layout import Layout, build
from .pipeline import Processed, process, read_logs
from .solution import Solution, solution

__all__ = ["Alignment", "GnssFormat", "ImuFormat", "Layout", "ProcessConfig", "Processed", "Solution", "align",
           "build", "dumps", "load_config", "process", "read_logs", "save_config", "solution"]
