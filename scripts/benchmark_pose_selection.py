"""Validation error against the number of poses, for selected and for random poses (SIMULATED TX60).

2000 candidate configurations drawn like the embedded campaign; k of them chosen by
pincal.identification.pose_selection (O1 and O4) or at random; each set measured on the Table 2 truth with
0.010 mm / 0.003 deg noise (5 noise draws; 5 random sets per k), calibrated (LM, poe42) and
validated on 200 other random poses. Reported: the mean validation ACPE [mm] and the model's
error against the noise-free truth over the workspace [mm].

Usage: python scripts/benchmark_pose_selection.py [--ks 10,15,20,30,50] [--draws 5] [--candidates 2000]
"""

from __future__ import annotations

import argparse

import numpy as np

from pincal.identification import CalibrationSettings, calibrate
from pincal.identification.pose_selection import select_poses
from pincal.kinematics.tables import format_table
from pincal.measurements import MeasurementSet
from pincal.measurements.datasets import tx60
from pincal.measurements.simulation import (
    TX60_CAMPAIGN_BOX,
    TX60_CAMPAIGN_JOINT_RANGE_DEG,
    TrackerNoise,
    configurations_in_box,
    simulate_campaign,
    table2_truth,
)

NOISE = TrackerNoise(1e-5, float(np.radians(0.003)))
SETTINGS = CalibrationSettings(uncertainty_samples=0)


def measure(truth, Q, rng):
    T = truth.forward(Q)
    pos = T[:, :3, 3] + rng.normal(scale=NOISE.sigma_position_m, size=(len(Q), 3))
    from pincal import lie

    rot = lie.exp3(rng.normal(scale=NOISE.sigma_orientation_rad, size=(len(Q), 3))) @ T[:, :3, :3]
    return MeasurementSet(Q, pos, rot, source="simulated: selected or random poses")


def run(nominal, truth, Q, valid, workspace, rng):
    r = calibrate(nominal, measure(truth, Q, rng), method="lm", validation=valid, settings=SETTINGS)
    model_error = np.linalg.norm(r.model.forward(workspace)[:, :3, 3] - truth.forward(workspace)[:, :3, 3], axis=1)
    return r.validation_after.acpe_mm, float(model_error.mean() * 1e3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ks", default="10,15,20,30,50")
    parser.add_argument("--draws", type=int, default=5)
    parser.add_argument("--candidates", type=int, default=2000, help="candidate configurations (default: 2000)")
    args = parser.parse_args()
    nominal = tx60()
    truth = table2_truth(nominal)
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    rng = np.random.default_rng(0)
    candidates = configurations_in_box(nominal, args.candidates, rng, TX60_CAMPAIGN_BOX, (-limits, limits))
    valid = simulate_campaign(
        nominal, truth, 200, seed=99, noise=NOISE, workspace=TX60_CAMPAIGN_BOX, joint_bounds=(-limits, limits)
    ).measurements
    workspace = configurations_in_box(nominal, 1000, rng, TX60_CAMPAIGN_BOX, (-limits, limits))
    floor = np.linalg.norm(valid.positions - truth.forward(valid.joints)[:, :3, 3], axis=1).mean() * 1e3
    rows = []
    for k in (int(x) for x in args.ks.split(",")):
        row = [k]
        for index in ("O1", "O4"):
            sel = select_poses(nominal, candidates, k, index=index)
            out = np.array([run(nominal, truth, sel.configurations, valid, workspace, rng) for _ in range(args.draws)])
            row += [f"{out[:, 0].mean():.4f}", f"{out[:, 1].mean():.4f}", f"{sel.observability.O1:.4f}"]
        rand = []
        for _ in range(args.draws):
            Q = candidates[rng.choice(len(candidates), k, replace=False)]
            rand.append(run(nominal, truth, Q, valid, workspace, rng))
        rand = np.array(rand)
        row += [f"{rand[:, 0].mean():.4f}", f"{rand[:, 1].mean():.4f}", f"{rand[:, 1].max():.4f}"]
        rows.append(row)
    headers = [
        "k",
        "O1-sel valid ACPE",
        "O1-sel model err",
        "O1 of set",
        "O4-sel valid ACPE",
        "O4-sel model err",
        "O1 of set",
        "random valid ACPE",
        "random model err",
        "random worst model err",
    ]
    print(
        format_table(
            headers,
            rows,
            title=f"TX60 (SIMULATED), poe42, LM; mm; validation noise floor {floor:.4f} mm; "
            f"{args.draws} draws per entry",
        )
    )


if __name__ == "__main__":
    main()
