"""Views of a target chosen by select-poses against random views: a sensor on the hand (SIMULATED TX60).

Per truth (a TX60 whose joint placements are moved, 2 mm and 0.3 deg per axis, seeded) and per
number of views k: 150 candidate views of one fixed target planned by
``HandSensor.candidate_configurations`` (uniform sensor orientations, the target within 20 mm
of the sensor frame's origin, joints by inverse kinematics within the limits); k of them chosen
by ``select_poses`` (O1 on the hand-sensor kind's own Jacobian: kinematics, mounting, target)
or at random (10 random sets). Each set is read by the truth with the true mounting (1-2 mm and
0.6-1.1 deg off the nominal one, which starts the calibration), noise 0.010 mm per axis (4
draws), calibrated by plain LM on the revolute model, and judged on held-out views by where the
calibrated model puts the sensor's origin against where it truly is, after the best rigid fit
[mm] (:func:`pincal.identification.pose_campaigns.held_out_hand_error_mm`, RMS over the draws).

Columns: the chosen set's error; the random sets' median, best and worst; the share of random
sets the chosen one beats; O1 of the chosen and of a random set.

Usage: python scripts/benchmark_hand_poses.py [--truths 8] [--ks 20,30] [--quick]
"""

from __future__ import annotations

import argparse

import numpy as np

import pincal
from pincal import lie
from pincal.identification.kinds import HandSensor
from pincal.identification.pose_campaigns import SELECTION_HEADERS, held_out_hand_error_mm, selection_row
from pincal.identification.pose_selection import select_poses
from pincal.kinematics.tables import format_table
from pincal.measurements.simulation import perturb_joint_placements

TARGET = np.array([0.35, 0.2, 0.1])  # base frame [m]
MOUNT = np.eye(4)
MOUNT[2, 3] = 0.12  # the sensor 120 mm along the flange's z axis
TRUE_MOUNT = MOUNT @ lie.exp6(np.array([1e-3, -1e-3, 2e-3, 0.01, -0.01, 0.02]))
FIT = dict(method="lm", error_model="revolute", prior=None, compliance=None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--truths", type=int, default=8, help="truths (seeds) (default: 8)")
    parser.add_argument("--ks", default="20,30", help="numbers of views (default: 20,30)")
    parser.add_argument("--random-sets", type=int, default=10, help="random sets per entry (default: 10)")
    parser.add_argument("--draws", type=int, default=4, help="noise draws per set (default: 4)")
    parser.add_argument("--quick", action="store_true", help="one truth, k = 20, 2 random sets, 1 draw (a smoke run)")
    args = parser.parse_args()
    if args.quick:
        args.truths, args.ks, args.random_sets, args.draws = 1, "20", 2, 1
    model = pincal.load_robot("tx60")
    nominal = pincal.PoeModel.from_pinocchio(model, "flange", "shoulder")
    options = dict(targets=TARGET[None], sensor_pose=MOUNT, range_m=0.02, orientation=False)
    rows = []
    for seed in range(args.truths):
        truth = pincal.PoeModel.from_pinocchio(perturb_joint_placements(model, seed), "flange", "shoulder")
        rng = np.random.default_rng(seed)
        Q = HandSensor.candidate_configurations(nominal, 150, rng, **options)
        for k in (int(x) for x in args.ks.split(",")):
            sel = select_poses(nominal, Q, k, error_model="revolute", frame="hand", **options)
            held = Q[rng.choice(np.setdiff1d(np.arange(len(Q)), sel.indices), 60, replace=False)]
            sets = [sel.indices] + [
                np.random.default_rng(100 + j).choice(len(Q), k, replace=False) for j in range(args.random_sets)
            ]
            errors = [
                held_out_hand_error_mm(
                    nominal, truth, MOUNT, TRUE_MOUNT, TARGET, Q[s], held, draws=args.draws, seed=1000, **FIT
                )
                for s in sets
            ]
            rows.append(selection_row(seed, k, errors, sel))
    headers = list(SELECTION_HEADERS)
    title = (
        f"SIMULATED TX60, a sensor on the hand: chosen against random views of one target, held-out RMS error of "
        f"the sensor's origin after a rigid fit [mm] ({args.random_sets} random sets, {args.draws} noise draws each)"
    )
    print(format_table(headers, rows, title=title))


if __name__ == "__main__":
    main()
