"""Measurements: sets of joint readings and tracker measurements, their CSV files, simulated campaigns.

The second stage of pincal's flow: it builds on the kinematics and never imports identification,
output, view or the command line. :class:`MeasurementSet` lives in :mod:`.sets`, the CSV format
in :mod:`.measurement_files`, the configurations format in :mod:`.configurations`, the simulator
in :mod:`.simulation` and the embedded SIMULATED data in :mod:`.datasets`. Rows without a reading
(touch probe, ball bar) name the :class:`~pincal.measurements.features.Feature` they touched
(:mod:`.features`, :mod:`.contact_files`, :mod:`.contact_simulation`).
"""

from pincal.measurements.features import Feature
from pincal.measurements.measurement_files import (
    ANGLE_UNITS,
    JOINT_LIMIT_TOL,
    LENGTH_UNITS,
    QUATERNION_NORM_TOL,
    DataError,
    csv_cells,
    matrix_to_quaternion,
    quaternion_to_matrix,
    read_csv_lines,
    read_measurements,
    write_measurements,
)
from pincal.measurements.sets import IDENTIFICATION_SHARE, MeasurementSet

__all__ = [
    "ANGLE_UNITS",
    "IDENTIFICATION_SHARE",
    "JOINT_LIMIT_TOL",
    "LENGTH_UNITS",
    "QUATERNION_NORM_TOL",
    "DataError",
    "Feature",
    "MeasurementSet",
    "csv_cells",
    "matrix_to_quaternion",
    "quaternion_to_matrix",
    "read_csv_lines",
    "read_measurements",
    "write_measurements",
]
