"""Joint compliance on REAL measurements: the ABB IRB 120 set of Wu et al. (2015), with and without the block.

The data (not in the repository; README of the data folder): 36 configurations x 3 points on the
tool, laser-measured in the device's frame, and two test sets of a further tool point measured
once at the zero configuration ("home") and then at 10 and 30 other configurations. Protocol per
row of the table:

1. calibrate on the 108 calibration rows (position only, the 3 points estimated), in the robot's
   base frame (rows mapped by ``base_frame.json``) or in the device's frame (``frame="tracker"``,
   the device-from-base transform estimated);
2. predict each test point: with the calibrated model ``G(q)`` (its deflection under gravity
   included, at home too) and the device-from-base transform ``T`` (identity in the base frame),
   ``p_tool = (T G(0))^-1 p_home`` and ``p(q) = T G(q) p_tool``;
3. report the mean distance to the measured test points [mm].

The README of the data quotes plain geometric LM (scipy, base frame): 0.18 mm on the calibration
rows, 0.29 / 0.32 mm on the test sets.

Usage: python scripts/benchmark_compliance_real.py ../shared/data/irb120 [--method lm]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from pincal import PoeModel, lie
from pincal.compliance import ComplianceSettings
from pincal.identification import CalibrationSettings, calibrate
from pincal.measurements import MeasurementSet, read_measurements
from pincal.robots import load_urdf
from pincal.tables import format_table


def read_set(path: Path, poe: PoeModel) -> tuple[MeasurementSet, np.ndarray | None]:
    """The rows, and the home position of a test file's point [m] (device frame)."""
    m = read_measurements(path, poe)
    home = None
    for line in path.read_text().splitlines():
        found = re.search(r"zero configuration, same frame: ([-\d.]+) ([-\d.]+) ([-\d.]+) mm", line)
        if found:
            home = np.array([float(x) for x in found.groups()]) * 1e-3
    return m, home


def to_base(m: MeasurementSet, base: dict) -> MeasurementSet:
    """Rows in the robot's base frame: ``p_base = R^T (p_device - origin)``."""
    R = np.array(base["rotation_columns_are_base_axes"])
    origin = np.array(base["origin_mm"]) * 1e-3
    return dataclasses.replace(m, positions=(m.positions - origin) @ R)


#: A guess of the IRB 120's link masses [kg] and centres of mass in each joint's frame [m] (ABB
#: states about 25 kg for the arm, not per link): the "documented way to give masses" compared
#: with the model-free basis.
GUESSED_MASSES = {
    "j2": (3.0, (0.0, 0.0, 0.135)),
    "j3": (3.5, (0.0, 0.0, 0.035)),
    "j4": (1.5, (0.15, 0.0, 0.0)),
    "j5": (0.6, (0.0, 0.0, 0.0)),
    "j6": (0.3, (0.04, 0.0, 0.0)),
}


def with_guessed_masses(poe: PoeModel) -> PoeModel:
    """The chain on a copy of its model whose links carry :data:`GUESSED_MASSES` (as <inertial> in a URDF would)."""
    model = pin.Model(poe.model)
    for name, (mass, com) in GUESSED_MASSES.items():
        model.inertias[model.getJointId(name)] = pin.Inertia(mass, np.array(com), np.eye(3) * 1e-3)
    return PoeModel.from_pinocchio(model, poe.tool_frame, poe.base_frame)


def main() -> None:
    """Run every frame x error model x compliance setting and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path, help="the IRB 120 data folder (e.g. ../shared/data/irb120)")
    parser.add_argument("--method", default="lm", help="identification method (default: lm)")
    args = parser.parse_args()
    folder = args.data
    poe = PoeModel.from_pinocchio(load_urdf(folder / "irb120_nominal.urdf"), "flange")
    base = json.loads((folder / "base_frame.json").read_text())
    cal, _ = read_set(folder / "calibration.csv", poe)
    tests = [read_set(folder / name, poe) for name in ("test1.csv", "test2.csv")]
    variants = {
        "none": None,
        "default (all varying joints)": ComplianceSettings(),
        "j2, j3": ComplianceSettings(joints=("j2", "j3")),
        "torque basis, guessed masses": ComplianceSettings(basis="torque"),
    }
    massive = with_guessed_masses(poe)
    settings = CalibrationSettings(uncertainty_samples=0)
    rows = []
    for frame in ("base", "tracker"):
        data = to_base(cal, base) if frame == "base" else cal
        for error_model in ("poe42", "revolute"):
            for label, compliance in variants.items():
                t0 = time.perf_counter()
                chain = massive if "guessed" in label else poe
                result = calibrate(
                    chain, data, args.method, error_model, frame=frame,
                    settings=settings, compliance=compliance,
                )  # fmt: skip
                elapsed = time.perf_counter() - t0
                X = np.eye(4) if result.tracker is None else result.tracker
                means = []
                for m, home in tests:
                    assert home is not None
                    if frame == "base":
                        m, home = (
                            to_base(m, base),
                            (home - np.array(base["origin_mm"]) * 1e-3)
                            @ np.array(base["rotation_columns_are_base_axes"]),
                        )
                    p_tool = lie.act(lie.inverse(X @ result.model.forward(np.zeros(poe.n_joints))), home)
                    predicted = lie.act(X @ result.model.forward(m.joints), p_tool)
                    means.append(np.linalg.norm(predicted - m.positions, axis=1).mean() * 1e3)
                n_c = int(result.free[result.problem.compliance_block].sum())
                rows.append(
                    [
                        frame,
                        error_model,
                        label,
                        f"{n_c}",
                        f"{result.identification_after.acpe_mm:.4f}",
                        f"{means[0]:.4f}",
                        f"{means[1]:.4f}",
                        f"{elapsed:.2f}",
                    ]
                )
    headers = ["frame", "model", "compliance", "free c", "cal [mm]", "test1 [mm]", "test2 [mm]", "time [s]"]
    title = f"REAL data, ABB IRB 120 (Wu et al. 2015), method {args.method}: mean position errors"
    print(format_table(headers, rows, title))


if __name__ == "__main__":
    main()
