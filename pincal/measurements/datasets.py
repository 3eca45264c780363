"""The embedded default data: a simulated TX60 campaign (not real measurements).

160 configurations of the packaged TX60, measured in the shoulder frame {S} by a simulated
tracker on a "truth" robot: the nominal model plus the errors of the paper's Table 2 (read as
:data:`pincal.measurements.simulation.TABLE2` says), with Gaussian noise of 0.010 mm and 0.003 deg
per axis. The CSV in
``pincal/measurements/data`` is written by :func:`write_default_data` (``scripts/make_default_data.py``) and
its header comment says that it is simulated and how; a test regenerates it and compares.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from pincal.kinematics.poe import PoeModel
from pincal.kinematics.robots import load_robot
from pincal.measurements.measurement_files import read_measurements, write_measurements
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import (
    TX60_CAMPAIGN_BOX,
    TX60_CAMPAIGN_JOINT_RANGE_DEG,
    SimulatedCampaign,
    TrackerNoise,
    simulate_campaign,
    table2_truth,
)

DEFAULT_DATA_FILE = "tx60_table2_simulated.csv"
DEFAULT_SEED = 0
DEFAULT_POSES = 160
DEFAULT_NOISE = TrackerNoise(sigma_position_m=1e-5, sigma_orientation_rad=float(np.radians(0.003)))


def tx60() -> PoeModel:
    """The packaged TX60 between its shoulder frame {S} and flange {H}."""
    return PoeModel.from_pinocchio(load_robot("tx60"), "flange", "shoulder")


def default_campaign(nominal: PoeModel | None = None) -> SimulatedCampaign:
    """Simulate the embedded default campaign (deterministic: fixed seed)."""
    nominal = nominal or tx60()
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    return simulate_campaign(
        nominal,
        table2_truth(nominal),
        n_poses=DEFAULT_POSES,
        seed=DEFAULT_SEED,
        noise=DEFAULT_NOISE,
        workspace=TX60_CAMPAIGN_BOX,
        joint_bounds=(-limits, limits),
        label="pincal's embedded default data",
    )


def default_data_comment() -> str:
    """The header comment of the embedded CSV."""
    ranges = ", ".join(f"{r:g}" for r in TX60_CAMPAIGN_JOINT_RANGE_DEG)
    return "\n".join(
        [
            "simulated data, not real measurements: pincal's embedded default TX60 campaign",
            "made by pincal.measurements.datasets.default_campaign(); "
            "regenerate with: python scripts/make_default_data.py",
            "robot: urdf/tx60.urdf, chain shoulder -> flange; rows are in the shoulder frame {S}",
            "truth: nominal TX60 plus the errors of Qiao et al. (2024) Table 2, read as pincal reads them",
            "  (dw [rad] and dv [mm] added to the twists, tool error g_SH exp(dxi_SH); docs/benchmarks.md)",
            f"poses: {DEFAULT_POSES} configurations, joints uniform within +-({ranges}) deg of zero,",
            f"  flange at most {-TX60_CAMPAIGN_BOX[0][2]:g} m below the shoulder; seed {DEFAULT_SEED}",
            f"tracker noise: Gaussian, {DEFAULT_NOISE.describe()}",
            "columns: joints [deg], flange position [mm], flange orientation as a unit quaternion",
        ]
    )


def write_default_data(path: str | Path) -> None:
    """Write the embedded default campaign as CSV (deg, mm, quaternions)."""
    campaign = default_campaign()
    write_measurements(
        path,
        campaign.measurements,
        joint_unit="deg",
        length_unit="mm",
        orientation="quaternion",
        comment=default_data_comment(),
        joint_kinds=campaign.nominal.joint_kinds,
    )


def default_data_path() -> Path:
    """Path of the embedded CSV inside the installed package."""
    return Path(str(resources.files("pincal.measurements"))) / "data" / DEFAULT_DATA_FILE


def load_default(nominal: PoeModel | None = None) -> tuple[PoeModel, MeasurementSet]:
    """The TX60 model and the embedded simulated measurements (read from the packaged CSV)."""
    nominal = nominal or tx60()
    return nominal, read_measurements(default_data_path(), nominal)
