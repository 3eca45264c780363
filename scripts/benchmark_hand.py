"""A sensor on the hand against a laser tracker: the same SIMULATED TX60 poses and noise, the absolute error.

For each case and seed (:func:`pincal.identification.hand_campaigns.hand_versus_tracker`): a TX60
whose joint placements are moved (2 mm, 0.3 deg per axis, seeded), a sensor 100 mm along the
flange's z axis (the true mounting 1-2 mm and 0.6-1.1 deg off the nominal one, which starts the
calibration), fixed targets placed where the nominal sensor looks at random reference
configurations, poses planned around them (sensor turned up to 40 deg, targets within +-20 mm of
the sensor's origin), noise 0.010 mm (0.003 deg) per axis. The tracker campaign measures the
sensor's origin (a reflector there; or, with orientations, a 6-DOF target's pose) at the very same
configurations with the same noise, in its own frame. Both are calibrated alike; the figure is
the RMS distance [mm] between where each calibrated model puts the sensor's origin and where it
truly is, on held-out configurations of the same campaign, after the best rigid fit of one onto
the other (neither data set fixes the base frame). The "after scale" columns forgive one scale
factor too (a similarity fit): with several targets the hand-sensor data see lengths only through
the sensor's readings (+-20 mm), not the distances between the targets, and what they lose is
mostly the scale.

Columns (over the seeds): the nominal model's mean error; the median errors of the hand-sensor and
the tracker calibrations; the median of the per-seed ratios hand / tracker and the seeds within
1.5x; the same ratio after the scale is forgiven. Medians, because a seed whose target sits where
the arm is poorly conditioned makes both calibrations poor and would dominate a mean. Rows per case
and fit (``lm``: plain Levenberg-Marquardt on the revolute model, rigid; ``default``:
``pincal.calibrate``'s defaults).

Usage: python scripts/benchmark_hand.py [--seeds 8] [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import pincal
from pincal.identification.hand_campaigns import hand_versus_tracker
from pincal.kinematics.tables import format_table
from pincal.measurements.simulation import TX60_CAMPAIGN_BOX, TX60_CAMPAIGN_JOINT_RANGE_DEG

#: (name, targets, orientation readings, configurations identifying, held out).
CASES = (
    ("1 target, positions", 1, False, 60, 60),
    ("1 target, poses", 1, True, 60, 60),
    ("3 targets, positions", 3, False, 90, 90),
)
FITS = {
    "lm": dict(method="lm", error_model="revolute", prior=None, compliance=None),
    "default": {},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8, help="seeds per case (default: 8)")
    parser.add_argument("--quick", action="store_true", help="one seed, the first case, the lm fit (a smoke run)")
    args = parser.parse_args()
    cases, fits = (CASES[:1], {"lm": FITS["lm"]}) if args.quick else (CASES, FITS)
    if args.quick:
        args.seeds = 1
    model = pincal.load_robot("tx60")
    mount = np.eye(4)
    mount[2, 3] = 0.1
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    simulation = dict(workspace=TX60_CAMPAIGN_BOX, joint_bounds=(-limits, limits))
    headers = ["case", "fit", "nominal", "hand", "tracker", "hand / tracker", "within 1.5x", "after scale"]
    rows = []
    t = time.perf_counter()
    for name, n_targets, orientation, n_id, n_out in cases:
        for fit, settings in fits.items():
            runs = [
                hand_versus_tracker(
                    model, "flange", "shoulder", mount, n_id, n_out, seed, n_targets, orientation,
                    simulation=simulation, **settings,
                )
                for seed in range(args.seeds)
            ]  # fmt: skip
            ratios = np.array([r.ratio for r in runs])
            scaled = [r.hand_similarity_mm / r.tracker_similarity_mm for r in runs]
            rows.append(
                [
                    f"{name} ({n_id} + {n_out})",
                    fit,
                    f"{np.mean([r.nominal_mm for r in runs]):.3f}",
                    f"{np.median([r.hand_mm for r in runs]):.4f}",
                    f"{np.median([r.tracker_mm for r in runs]):.4f}",
                    f"{np.median(ratios):.2f}",
                    f"{int(np.sum(ratios <= 1.5))} of {len(runs)}",
                    f"{np.median(scaled):.2f}",
                ]
            )
            print(f"  {name}, {fit}: per seed hand / tracker " + " ".join(f"{v:.2f}" for v in ratios), flush=True)
    title = (
        f"SIMULATED TX60: a sensor on the hand against a tracker at the same poses and noise; {args.seeds} "
        "seeds, RMS error [mm] of the sensor origin on held-out configurations after a rigid fit (medians)"
    )
    print(format_table(headers, rows, title=title))
    print(f"total {time.perf_counter() - t:.0f} s")


if __name__ == "__main__":
    main()
