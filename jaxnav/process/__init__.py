"""Processing a user's own logs: IMU and GNSS files in, a navigation solution out.

:func:`read_logs` reads the files as a :class:`ProcessConfig` describes them, :func:`process`
checks the logs before any filtering (:mod:`~jaxnav.process.checks`), aligns
(:mod:`~jaxnav.process.align`, for every IMU grade), lays the log out for the filters
(:mod:`~jaxnav.process.layout`), filters and smooths, and returns each :class:`Solution` with
the scores at any withheld fixes; :mod:`jaxnav.io.writers` writes them as CSV, RTKLIB
``.pos``, GeoJSON and KML. The ``jaxnav process`` command does all of it.
"""

from .align import Alignment, align
from .checks import Check, LogCheckError
from .config import GnssFormat, ImuFormat, ProcessConfig, dumps, load_config, save_config
from .layout import Layout, build
from .pipeline import Processed, check, process, read_logs
from .solution import Solution, solution

__all__ = ["Alignment", "Check", "GnssFormat", "ImuFormat", "Layout", "LogCheckError", "ProcessConfig", "Processed",
           "Solution", "align", "build", "check", "dumps", "load_config", "process", "read_logs", "save_config", "solution"]
