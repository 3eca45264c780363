"""Contacts chosen by select-poses against random contacts: a touch probe on pivots and a ball bar (SIMULATED TX60).

Per truth (a TX60 whose joint placements are moved, 2 mm and 0.3 deg per axis, seeded) and per
number of configurations k: 150 candidate contacts planned on the nominal model by
``TouchProbe.candidate_configurations`` (two fixed pivots in turn, then placements of a 300 mm
ball bar, two configurations each; joints by inverse kinematics inside the TX60 campaign box); k
of them chosen by ``select_poses`` (O1 on the probe kind's own Jacobian: kinematics, tool point,
pivots; a bar placement's two ends together) or at random (whole placements,
``random_candidates``). Each set is touched by the truth with a tool point 1.2 mm off the nominal
one (jogged from each planned configuration onto its feature, noise 0.010 mm per axis, 4 draws),
calibrated by plain LM on the revolute model and judged by the calibrated tool point against the
truth's on 60 held-out configurations, after the best rigid fit [mm]
(:func:`pincal.identification.pose_campaigns.held_out_probe_error_mm`, RMS over the draws). A
random set too poor to calibrate (too few residuals: many bar placements) counts as lost.

Columns: the chosen set's error; the random sets' median, best and worst; the share of random
sets the chosen one beats; O1 of the chosen and of a random set.

Usage: python scripts/benchmark_probe_poses.py [--truths 8] [--ks 30,40] [--quick]
"""

from __future__ import annotations

import argparse

import numpy as np

import pincal
from pincal.identification.kinds import Feature, TouchProbe
from pincal.identification.pose_campaigns import SELECTION_HEADERS, held_out_probe_error_mm, selection_row
from pincal.identification.pose_selection import random_candidates, select_poses
from pincal.kinematics.tables import format_table
from pincal.measurements.simulation import TX60_CAMPAIGN_BOX, configurations_in_box, perturb_joint_placements

STYLUS = np.array([0.004, -0.006, 0.12])  # the nominal tool point in the flange frame [m]
TRUE_STYLUS = STYLUS + np.array([0.5e-3, -0.3e-3, 1e-3])
FEATURES = (Feature("P1", "point", np.array([0.4, 0.1, 0.2])), Feature("P2", "point", np.array([0.3, -0.3, 0.1])))
OPTIONS = dict(features=FEATURES, tool_points=STYLUS, length_m=0.3)
FIT = dict(method="lm", error_model="revolute", prior=None, compliance=None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--truths", type=int, default=8, help="truths (seeds) (default: 8)")
    parser.add_argument("--ks", default="30,40", help="numbers of configurations (default: 30,40)")
    parser.add_argument("--candidates", type=int, default=150, help="planned candidates (default: 150)")
    parser.add_argument("--random-sets", type=int, default=10, help="random sets per entry (default: 10)")
    parser.add_argument("--draws", type=int, default=4, help="noise draws per set (default: 4)")
    parser.add_argument("--quick", action="store_true", help="one truth, k = 30, 2 random sets, 1 draw (a smoke run)")
    args = parser.parse_args()
    if args.quick:
        args.truths, args.ks, args.random_sets, args.draws = 1, "30", 2, 1
    model = pincal.load_robot("tx60")
    nominal = pincal.PoeModel.from_pinocchio(model, "flange", "shoulder")
    rows = []
    for seed in range(args.truths):
        truth = pincal.PoeModel.from_pinocchio(perturb_joint_placements(model, seed + 1), "flange", "shoulder")
        rng = np.random.default_rng(seed)
        Q = TouchProbe.candidate_configurations(nominal, args.candidates, rng, TX60_CAMPAIGN_BOX, **OPTIONS)
        planned = TouchProbe.candidate_rows(nominal, Q, **OPTIONS)
        held = configurations_in_box(truth, 60, np.random.default_rng(1000 + seed), TX60_CAMPAIGN_BOX)
        for k in (int(x) for x in args.ks.split(",")):
            sel = select_poses(nominal, Q, k, error_model="revolute", frame="probe", **OPTIONS)
            sets = [sel.indices] + [
                random_candidates(planned, len(Q), k, np.random.default_rng(100 + j)) for j in range(args.random_sets)
            ]
            errors = []
            for s in sets:
                try:
                    errors.append(
                        held_out_probe_error_mm(
                            nominal, truth, TRUE_STYLUS, Q[s], held, draws=args.draws, seed=2000, options=OPTIONS, **FIT
                        )
                    )
                except pincal.InputError:  # too few residuals to calibrate
                    errors.append(np.inf)
            rows.append(selection_row(seed, k, errors, sel))
    headers = list(SELECTION_HEADERS)
    title = (
        f"SIMULATED TX60, a touch probe on two pivots and a 300 mm ball bar: chosen against random contacts, held-out "
        f"RMS error of the tool point after a rigid fit [mm] ({args.random_sets} random sets, {args.draws} noise "
        "draws each)"
    )
    print(format_table(headers, rows, title=title))


if __name__ == "__main__":
    main()
