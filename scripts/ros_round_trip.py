"""A UR arm from its xacro description, calibrated on SIMULATED data, and the calibration put back into the xacro.

The round trip of docs/guide/ros.md: expand ``ur.urdf.xacro`` (a clone of
Universal_Robots_ROS2_Description, no ROS needed), simulate a tracker campaign on a robot whose six
joint origins and tool are off by up to 1 mm / 1 mrad (SIMULATED truth), calibrate, write the UR
calibration file (``pincal export --format ur-kinematics``), expand the xacro again with
``kinematics_params:=`` that file, and compare its tool0 with the calibrated model on random
configurations: the file alone (the tool side it cannot hold), the file with the stated tool
correction, and both against the truth. Also the DH and modified DH tables' residuals.

    python scripts/ros_round_trip.py --ur-description ~/src/Universal_Robots_ROS2_Description --ur-type ur5e
    python scripts/ros_round_trip.py --xacro tests/data/ur_like/urdf/ur_like.urdf.xacro   # the test fixture
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import pincal
from pincal.kinematics.error_model import make_error_model
from pincal.kinematics.lie import log3
from pincal.measurements.simulation import simulate_campaign
from pincal.output.dh import dh_table
from pincal.output.ros_kinematics import write_ur_kinematics


def gaps_mm_deg(A: np.ndarray, B: np.ndarray) -> tuple[float, float, float]:
    """Mean and max position [mm] and max angle [deg] between two pose sets."""
    position = np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1) * 1e3
    angle = np.degrees(np.linalg.norm(log3(A[:, :3, :3] @ np.swapaxes(B[:, :3, :3], -1, -2)), axis=1))
    return float(position.mean()), float(position.max()), float(angle.max())


def main() -> None:
    """Run the round trip and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--ur-description", type=Path, help="a clone of Universal_Robots_ROS2_Description")
    where.add_argument("--xacro", type=Path, help="any UR-like xacro taking kinematics_params:= (e.g. the fixture)")
    parser.add_argument("--ur-type", default="ur5e", help="ur_type:= for ur_description (default: ur5e)")
    parser.add_argument("--poses", type=int, default=60, help="SIMULATED configurations (default: 60)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    if args.ur_description is not None:
        xacro, xacro_args = args.ur_description / "urdf" / "ur.urdf.xacro", {"ur_type": args.ur_type, "name": "ur"}
    else:
        xacro, xacro_args = args.xacro, {}
    nominal = pincal.PoeModel.from_pinocchio(pincal.load_urdf(xacro, xacro_args), "tool0")
    em = make_error_model("revolute", nominal)
    rng = np.random.default_rng(args.seed)
    truth = em.poe(rng.uniform(-1e-3, 1e-3, em.n_params))  # SIMULATED: axes and tool off by up to 1 mm / 1 mrad
    data = simulate_campaign(nominal, truth, n_poses=args.poses, seed=args.seed, label="SIMULATED round trip")
    identification, validation = data.measurements.split(args.poses * 2 // 3, seed=args.seed)
    result = pincal.calibrate(nominal, identification, validation=validation, seed=args.seed)
    print(f"{xacro} {' '.join(f'{k}:={v}' for k, v in xacro_args.items())}: SIMULATED campaign, {args.poses} poses")
    print(result.table().splitlines()[-1])

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "kinematics.yaml"
        ur = write_ur_kinematics(result, path)
        again = pincal.load_urdf(xacro, {**xacro_args, "kinematics_params": str(path)})
    reloaded = pincal.PoeModel.from_pinocchio(again, "tool0")
    Q = nominal.random_configurations(1000, rng=args.seed + 1)
    calibrated, file_poses = result.model.forward(Q), reloaded.forward(Q)
    correction = ur.tool_correction.homogeneous
    rows = [
        ("nominal xacro vs calibrated model", gaps_mm_deg(nominal.forward(Q), calibrated)),
        ("xacro + kinematics file vs calibrated model", gaps_mm_deg(file_poses, calibrated)),
        ("  the same, tool0 times the stated correction", gaps_mm_deg(file_poses @ correction, calibrated)),
        ("calibrated model vs SIMULATED truth", gaps_mm_deg(calibrated, truth.forward(Q))),
    ]
    for convention in ("dh", "mdh"):
        table = dh_table(result, convention)
        rows.append((f"{convention} table vs calibrated model", gaps_mm_deg(table.forward(Q), calibrated)))
    print(f"error model {result.error_model.name}; 1000 random configurations inside the joint limits")
    width = max(len(name) for name, _ in rows)
    print(f"{'':{width}}  mean [mm]   max [mm]  max [deg]")
    for name, (mean, high, deg) in rows:
        print(f"{name:{width}}  {mean:9.3g}  {high:9.3g}  {deg:9.3g}")
    print("what the kinematics file cannot hold: " + ("; ".join(ur.losses()) or "nothing"))


if __name__ == "__main__":
    main()
