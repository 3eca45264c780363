"""``pincal select-poses``: choose k configurations to measure that maximise an observability index.

Any kind of measurement (``--frame``): the selection runs on the kind's own Jacobian
(:func:`pincal.identification.pose_selection.select_poses`); without ``--candidates`` the kind
draws them (:meth:`MeasurementKind.candidate_configurations
<pincal.identification.kinds.base.MeasurementKind.candidate_configurations>`: random inside the
limits for a tracker, views of the targets for a sensor on the hand).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from pincal.cli.common import (
    add_robot_arguments,
    add_sensor_pose_argument,
    add_workspace_arguments,
    describe_workspace,
    note_ignored_columns,
    poe_from_arguments,
    random_workspace,
    seed_value,
    sensor_pose_from_arguments,
    workspace_from_arguments,
)
from pincal.exceptions import InputError


def cmd_select_poses(args: argparse.Namespace) -> int:
    """Select poses and write them as a configurations CSV (degrees, mm for prismatic joints)."""
    from pincal.files import check_output_file
    from pincal.identification.kinds import KINDS
    from pincal.identification.pose_selection import select_poses
    from pincal.limits import CANDIDATES, CHAIN_JOINTS
    from pincal.measurements.configurations import read_configurations, write_configurations
    from pincal.measurements.simulation import tool_in_box

    out = check_output_file(args.out, args.force, (args.candidates, args.urdf))
    if args.k < 1:
        raise InputError(f"--k {args.k}: choose at least 1 pose")
    poe, label = poe_from_arguments(args)
    CHAIN_JOINTS.check(poe.n_joints, f"the chain {poe.base_frame} -> {poe.tool_frame}")
    box = workspace_from_arguments(args)
    where = "" if box is None else f", {describe_workspace(box)}"
    kind = KINDS[args.frame]
    options, typed = kind_options(args)
    settings = kind.candidate_settings(**options)
    if args.candidates:
        given = read_configurations(args.candidates, poe)
        note_ignored_columns(args.candidates, given.ignored)
        assert given.joints is not None
        CANDIDATES.check(len(given.joints), args.candidates)
        numbers = np.arange(len(given.joints)) if given.candidates is None else given.candidates
        keep = np.ones(len(given.joints), dtype=bool) if box is None else tool_in_box(poe, given.joints, box)
        if not keep.any():
            raise InputError(f"{args.candidates}: none of the {len(keep)} candidates puts the tool{where}")
        candidates, numbers = given.joints[keep], numbers[keep]
        source = f"{args.candidates} ({int(keep.sum())} of {len(keep)} candidates{where})"
    else:
        if args.n_candidates < 1:
            raise InputError(f"--n-candidates {args.n_candidates}: need at least 1")
        CANDIDATES.check(args.n_candidates, "--n-candidates")
        rng = np.random.default_rng(args.seed)
        box, floor = random_workspace(args, poe)
        print(f"random candidates: {floor}" if floor else "random candidates anywhere inside the joint limits")
        candidates = kind.candidate_configurations(poe, args.n_candidates, rng, box, None, **settings)
        numbers = np.arange(len(candidates))
        inside = f", {describe_workspace(box)}" if box is not None else ""
        how = "random configurations inside the joint limits" if not typed else f"candidates drawn for {typed}"
        source = f"{len(candidates)} {how}{inside} (seed {args.seed})"
    if args.k > len(candidates):
        raise InputError(f"--k {args.k}: more than the {len(candidates)} candidates")
    selection = select_poses(
        poe, candidates, args.k, index=args.index, error_model=args.error_model, frame=args.frame, **settings
    )
    o, r = selection.observability, selection.random_observability
    measured = "" if selection.n_measurable == len(candidates) else f" ({selection.n_measurable} measure something)"
    comment = "\n".join(
        [
            f"{args.k} poses selected by pincal select-poses from {source}{measured}",
            f"robot {label}, chain {poe.base_frame} -> {poe.tool_frame}, error model {args.error_model}, "
            f"frame {args.frame}{', ' + typed if typed else ''}, "
            f"{'position-only' if args.position_only else 'full-pose'} measurements, maximising {args.index}",
            f"observability (unit column scaling): selected O1 {o.O1:.6g} O4 {o.O4:.6g}; "
            f"a random set of the same size: O1 {r.O1:.6g} O4 {r.O4:.6g}",
            "candidate: the row's index among the candidates (0-based)",
        ]
    )
    write_configurations(out, poe, selection.configurations, candidates=numbers[selection.indices], comment=comment)
    print(
        f"selected {args.k} of {len(candidates)} candidates{measured} in {selection.wall_time_s:.2f} s: "
        f"O1 {o.O1:.4g} (random set: {r.O1:.4g}), O4 {o.O4:.3g} (random set: {r.O4:.3g}); wrote {out}"
    )
    return 0


def kind_options(args: argparse.Namespace) -> tuple[dict[str, Any], str]:
    """The measurement kind's planning options the arguments give (SI), and those arguments as typed.

    ``--position-only``, ``--target X Y Z`` [mm] (repeatable), ``--sensor-pose``, ``--range MM``.
    The kind refuses the ones it does not take (:meth:`MeasurementKind.candidate_settings`).

    Raises:
        InputError: a range that is not a finite positive length.
    """
    if args.range is not None and not (np.isfinite(args.range) and args.range > 0):
        raise InputError(f"--range {args.range:g}: expected a positive distance [mm]")
    targets = None if not args.target else np.asarray(args.target, dtype=float) * 1e-3
    if targets is not None and not np.all(np.isfinite(targets)):
        raise InputError("--target: expected finite X Y Z [mm]")
    options = {
        "orientation": not args.position_only,
        "targets": targets,
        "sensor_pose": sensor_pose_from_arguments(args),
        "range_m": None if args.range is None else args.range * 1e-3,
    }
    typed = [f"--target {' '.join(f'{v:g}' for v in t)}" for t in args.target or []]
    if args.sensor_pose is not None:
        typed.append("--sensor-pose " + " ".join(f"{v:g}" for v in args.sensor_pose))
    if args.range is not None:
        typed.append(f"--range {args.range:g}")
    return options, " ".join(typed)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``select-poses``."""
    from pincal.identification.settings import FRAMES

    p = sub.add_parser("select-poses", help="choose k configurations that maximise an observability index")
    add_robot_arguments(p)
    source = p.add_mutually_exclusive_group()
    source.add_argument(
        "--candidates",
        metavar="C.csv",
        help="configurations file of candidates (joint columns q1..qn, units in brackets; "
        "docs/reference/csv-formats.md)",
    )
    source.add_argument(
        "--n-candidates", type=int, default=2000, help="random candidates inside the limits (default: 2000)"
    )
    p.add_argument("--seed", type=seed_value, default=0, help="seed of the random candidates (default: 0)")
    p.add_argument("--k", type=int, required=True, help="number of poses to select")
    add_workspace_arguments(p)
    p.add_argument("--index", choices=["O1", "O4"], default="O1", help="index to maximise (default: O1)")
    p.add_argument(
        "--error-model", choices=["poe42", "revolute"], default="poe42", help="error model to identify (default: poe42)"
    )
    p.add_argument(
        "--position-only", action="store_true", help="the instrument will measure points (positions), not poses"
    )
    p.add_argument(
        "--frame",
        choices=FRAMES,
        default="base",
        help="what will measure, as for pincal calibrate: base or tracker (the tool in a fixed frame), hand (a "
        "sensor on the tool reading fixed targets: give --target) (default: base)",
    )
    p.add_argument(
        "--target",
        type=float,
        nargs=3,
        action="append",
        metavar=("X", "Y", "Z"),
        help="with --frame hand: a fixed target's position in the base frame [mm] (repeatable); without "
        "--candidates, the candidates are views of the targets planned by inverse kinematics",
    )
    add_sensor_pose_argument(p, "with --frame hand, the sensor's mounting (default: the tool frame itself)")
    p.add_argument(
        "--range",
        type=float,
        metavar="MM",
        help="with --frame hand: the largest distance from the sensor frame's origin at which it reads a target "
        "[mm]; candidates that put no target within it are not chosen (default: any, and 20 mm for planned views)",
    )
    p.add_argument(
        "--out", required=True, metavar="OUT.csv", help="configurations file to write (docs/reference/csv-formats.md)"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(func=cmd_select_poses)
