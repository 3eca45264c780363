"""Touch probe and ball bar against a tracker at the same poses and noise (SIMULATED TX60; probe_campaigns).

For each layout (pivots, spheres, a datum cube's planes, ball-bar pairs, planes with pairs) and
seed: a TX60 whose joint placements are moved (perturb_joint_placements: up to 2 mm and 0.3 deg
per axis), a 120 mm stylus, noise 0.01 mm per axis, and a tracker measuring the same tool point at
the same configurations with the same noise in its own frame. Both are calibrated (frame="probe"
and frame="tracker"); the figure is the RMS distance [mm] of the calibrated tool point from the
truth's at 200 held-out configurations of the same workspace, after the best rigid alignment
(neither data set fixes the base frame) and after the best similarity (for pivots and planes,
whose scale the calibration takes from the nominal model: the rigid figure then holds that
model's scale error). Ratios are probe over tracker; the target is 1.5.

Calibrations: pincal's default (error model, prior and compliance chosen by cross-validation),
and the fixed choice revolute without a prior (both data sets the same way). A second table
gives the probe 3 times the rows (other poses of the same truth and workspace) against the same
tracker campaign: a row on a sphere, a plane or a pair holds one residual, a tracker row three.

Usage: python scripts/benchmark_probes.py [--seeds 3] [--quick]
"""

from __future__ import annotations

import argparse
import time

from pincal.identification import calibrate
from pincal.identification.probe_campaigns import held_out_error_mm, make_probe_campaign
from pincal.kinematics.tables import format_table

#: (layouts, rows) of each campaign: a pair is one residual per two rows, so pairs get twice the rows.
LAYOUTS = (
    (("point",), 120),
    (("sphere",), 120),
    (("plane",), 120),
    (("pair",), 240),
    (("plane", "pair"), 240),
)
FIXED = {"method": "lm", "error_model": "revolute", "prior": None, "compliance": None}


def run(layouts: tuple[str, ...], n_rows: int, seed: int, fixed: bool, more: int = 1) -> list[str]:
    """One table row: the probe's (``more`` times the rows) and the tracker's held-out errors and their ratios."""
    c = make_probe_campaign(layouts, n_rows, seed)
    contacts = c.contacts if more == 1 else make_probe_campaign(layouts, more * n_rows, seed).contacts
    options = FIXED if fixed else {}
    t = time.perf_counter()
    probe = calibrate(c.nominal, contacts, frame="probe", **options)  # type: ignore[arg-type]
    elapsed = time.perf_counter() - t
    tracker = calibrate(c.nominal, c.tracker, frame="tracker", **options)  # type: ignore[arg-type]
    rigid = held_out_error_mm(probe, c), held_out_error_mm(tracker, c)
    similar = held_out_error_mm(probe, c, similarity=True), held_out_error_mm(tracker, c, similarity=True)
    scale_free = probe.gauge.scale_free
    warned = "scale-unobservable" in [w.code for w in probe.warnings]
    chosen = probe.selection.chosen.name if probe.selection is not None else "revolute (fixed)"
    return [
        "+".join(layouts),
        str(n_rows) if more == 1 else f"{more * n_rows} / {n_rows}",
        str(seed),
        "fixed" if fixed else "default",
        f"{rigid[1]:.4f}",
        f"{rigid[0]:.4f}",
        f"{rigid[0] / rigid[1]:.2f}",
        f"{similar[1]:.4f}",
        f"{similar[0]:.4f}",
        f"{similar[0] / similar[1]:.2f}" + (" *" if scale_free else ""),
        ("yes" if warned else "no") + ("" if warned == scale_free else " (!)"),
        chosen,
        f"{elapsed:.1f}",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds per layout (default: 3)")
    parser.add_argument("--quick", action="store_true", help="one seed, the fixed choice only")
    parser.add_argument("--layouts", help="only these rows of the table, e.g. point,plane+pair (default: all)")
    args = parser.parse_args()
    chosen = LAYOUTS
    if args.layouts:
        names = args.layouts.split(",")
        chosen = tuple((layouts, n) for layouts, n in LAYOUTS if "+".join(layouts) in names)
    seeds = 1 if args.quick else args.seeds
    modes = (True,) if args.quick else (False, True)
    print("SIMULATED TX60 campaigns: touch probe / ball bar vs tracker at the same poses and noise (0.01 mm per axis)")
    print("held-out RMS position error of the tool point [mm], 200 configurations; the machine may be loaded")
    rows = [run(layouts, n, seed, fixed) for layouts, n in chosen for fixed in modes for seed in range(seeds)]
    headers = ["features", "rows", "seed", "fit", "tracker", "probe", "ratio", "tracker sim", "probe sim", "ratio sim"]
    headers += ["scale warning", "probe's choice", "probe [s]"]
    print(format_table(headers, rows, title="rigid alignment, then similarity (sim: rotation, translation, scale)"))
    if not args.quick:
        one_dimensional = [(layouts, n) for layouts, n in chosen if layouts != ("point",)]
        more = [run(layouts, n, seed, True, 3) for layouts, n in one_dimensional for seed in range(seeds)]
        headers[1] = "rows probe / tracker"
        print(format_table(headers, more, title="the probe with 3 times the rows (fixed choice)"))
    print(
        "* no length in the data: the scale is the nominal model's (a similarity fit of the joint axes), so the "
        "comparable figure is the similarity-aligned one; (!) marks a scale warning that disagrees with the gauge"
    )


if __name__ == "__main__":
    main()
