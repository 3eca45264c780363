"""Size limits checked before the work starts, each with what it bounds, why, and how to raise it.

Every limit is a :class:`Limit`: its default keeps a run within about a minute and a gigabyte
on a laptop (figures measured on a shared 2-core machine, docs/guide/promises.md#limits); an
environment variable of the same name raises (or lowers) it, e.g.
``PINCAL_MAX_CHAIN_JOINTS=80 pincal calibrate ...``. A size over its limit is one line naming
the file or option, the size, the limit and the variable, and exit 2.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from pincal.exceptions import InputError


@dataclass(frozen=True)
class Limit:
    """A size limit that an environment variable of the same name changes.

    Attributes:
        name: the environment variable, e.g. ``"PINCAL_MAX_CANDIDATES"``.
        default: the limit without the variable.
        unit: what is counted (``"joints"``, ``"bytes"``), as in the message.
        why: what a larger size costs or risks (said in the message).
    """

    name: str
    default: int
    unit: str
    why: str

    @property
    def value(self) -> int:
        """The limit in force: the environment variable if set, else :attr:`default`.

        Raises:
            InputError: the variable is set to something other than a positive integer.
        """
        text = os.environ.get(self.name)
        if text is None:
            return self.default
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value < 1:
            raise InputError(f"{self.name}={text!r}: expected a positive integer (default {self.default})")
        return value

    def check(self, size: int, where: str) -> None:
        """Refuse ``size`` above the limit, naming ``where``, the limit and how to raise it.

        Raises:
            InputError: ``size`` is above :attr:`value`.
        """
        limit = self.value
        if size > limit:
            raise InputError(
                f"{where}: {size} {self.unit}, more than the limit of {limit} ({self.why}); "
                f"to allow more, set the environment variable {self.name}"
            )


#: Joints (of any kind) in a URDF, counted in its text before Pinocchio parses it.
URDF_JOINTS = Limit(
    "PINCAL_MAX_URDF_JOINTS",
    1000,
    "joint elements",
    "Pinocchio's URDF parser overflows its stack and crashes near 4000",
)
#: Bytes of a URDF file.
URDF_BYTES = Limit("PINCAL_MAX_URDF_BYTES", 50_000_000, "bytes", "a robot description is rarely above 1 MB")
#: Joints on the calibrated chain (``calibrate``, ``select-poses``).
CHAIN_JOINTS = Limit(
    "PINCAL_MAX_CHAIN_JOINTS",
    50,
    "joints on the chain",
    "time and memory grow with it: 100 joints took 51 s and 0.6 GB",
)
#: Rows of measurements a calibration fits (identification and validation together).
ROWS = Limit("PINCAL_MAX_ROWS", 50_000, "rows", "50,000 rows of a 6-joint arm take 16 s and 0.8 GB")
#: Candidate configurations of ``select-poses``.
CANDIDATES = Limit(
    "PINCAL_MAX_CANDIDATES", 20_000, "candidates", "20,000 candidates of a 6-joint arm take 18 s and 0.5 GB"
)
#: Bytes of a CSV file (measurements, configurations, targets), checked before it is read.
CSV_BYTES = Limit("PINCAL_MAX_CSV_BYTES", 50_000_000, "bytes", "reading takes about 4 times the file's size in memory")

#: Every limit, in the order the docs list them.
LIMITS = (URDF_JOINTS, URDF_BYTES, CHAIN_JOINTS, ROWS, CANDIDATES, CSV_BYTES)
