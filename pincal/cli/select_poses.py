"""``pincal select-poses``: choose k configurations to measure that maximise an observability index.

Any kind of measurement (``--frame``): the selection runs on the kind's own Jacobian
(:func:`pincal.identification.pose_selection.select_poses`); without ``--candidates`` the kind
draws them (:meth:`MeasurementKind.candidate_configurations
<pincal.identification.kinds.base.MeasurementKind.candidate_configurations>`: random inside the
limits for a tracker, views of the targets for a sensor on the hand, contacts with the features
for a touch probe or a ball bar). A probe's features are typed as a user with a datum cube, a
sphere, a pivot or a bar measures them, in mm in the base frame (:func:`features_from_arguments`):
``--feature LABEL point X Y Z``, ``--feature LABEL sphere X Y Z R``, ``--feature LABEL plane X Y Z
NX NY NZ [SIDE]`` (a point on the face, its normal, the face's side), ``--ball-bar L``; the
configurations file then says which feature each configuration touches.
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
        drawn = f"candidates planned for {args.frame}" if typed else "random candidates"
        print(f"{drawn}: {floor}" if floor else f"{drawn} anywhere inside the joint limits")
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
    order, touched = contact_lines(kind.candidate_rows(poe, selection.configurations, **settings), args.k)
    what = f"{'position-only' if args.position_only else 'full-pose'} measurements"
    what = "contacts without readings" if touched else what
    comment = "\n".join(
        [
            f"{args.k} poses selected by pincal select-poses from {source}{measured}",
            f"robot {label}, chain {poe.base_frame} -> {poe.tool_frame}, error model {args.error_model}, "
            f"frame {args.frame}{', ' + typed if typed else ''}, {what}, maximising {args.index}",
            f"observability (unit column scaling): selected O1 {o.O1:.6g} O4 {o.O4:.6g}; "
            f"a random set of the same size: O1 {r.O1:.6g} O4 {r.O4:.6g}",
            *touched,
            "candidate: the row's index among the candidates (0-based)",
        ]
    )
    chosen = selection.indices[order]
    write_configurations(out, poe, candidates[chosen], candidates=numbers[chosen], comment=comment)
    print(
        f"selected {args.k} of {len(candidates)} candidates{measured} in {selection.wall_time_s:.2f} s: "
        f"O1 {o.O1:.4g} (random set: {r.O1:.4g}), O4 {o.O4:.3g} (random set: {r.O4:.3g}); wrote {out}"
    )
    return 0


def kind_options(args: argparse.Namespace) -> tuple[dict[str, Any], str]:
    """The measurement kind's planning options the arguments give (SI), and those arguments as typed.

    ``--position-only``, ``--target X Y Z`` [mm] (repeatable), ``--sensor-pose``, ``--range MM``,
    ``--feature ...`` (repeatable), ``--ball-bar L``, ``--tool-point X Y Z``, ``--contact-tolerance MM``.
    The kind refuses the ones it does not take (:meth:`MeasurementKind.candidate_settings`).

    Raises:
        InputError: a range or tolerance that is not a finite positive length, a feature not as expected.
    """
    for option, value in (("--range", args.range), ("--contact-tolerance", args.contact_tolerance)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise InputError(f"{option} {value:g}: expected a positive distance [mm]")
    targets = None if not args.target else np.asarray(args.target, dtype=float) * 1e-3
    if targets is not None and not np.all(np.isfinite(targets)):
        raise InputError("--target: expected finite X Y Z [mm]")
    options = {
        "orientation": False if args.position_only else None,
        "targets": targets,
        "sensor_pose": sensor_pose_from_arguments(args),
        "range_m": None if args.range is None else args.range * 1e-3,
        "features": features_from_arguments(args.feature) or None,
        "tool_points": None if args.tool_point is None else np.asarray(args.tool_point, dtype=float) * 1e-3,
        "length_m": None if args.ball_bar is None else args.ball_bar * 1e-3,
        "tolerance_m": None if args.contact_tolerance is None else args.contact_tolerance * 1e-3,
    }
    typed = [f"--target {' '.join(f'{v:g}' for v in t)}" for t in args.target or []]
    typed += [f"--feature {' '.join(f)}" for f in args.feature or []]
    for option, values in (("--sensor-pose", args.sensor_pose), ("--tool-point", args.tool_point)):
        if values is not None:
            typed.append(f"{option} " + " ".join(f"{v:g}" for v in values))
    for option, value in (
        ("--range", args.range),
        ("--ball-bar", args.ball_bar),
        ("--contact-tolerance", args.contact_tolerance),
    ):
        if value is not None:
            typed.append(f"{option} {value:g}")
    return options, " ".join(typed)


#: ``--feature`` shapes: how many numbers each takes (a plane's side is optional) and what they are.
FEATURE_NUMBERS = {
    "point": ((3,), "X Y Z [mm]: the pivot"),
    "sphere": ((4,), "X Y Z R [mm]: the centre and the tool point's distance from it (sphere + tip radius)"),
    "plane": (
        (6, 7),
        "X Y Z NX NY NZ [SIDE] : a point on the face [mm], its normal, the face's side [mm, default 100]",
    ),
}
#: A plane's side when ``--feature LABEL plane`` gives none [mm].
DEFAULT_FACE_SIDE_MM = 100.0


def features_from_arguments(given: list[list[str]] | None) -> tuple[Any, ...]:
    """The ``--feature LABEL SHAPE NUMBERS`` (mm, base frame) as :class:`~pincal.identification.kinds.Feature` (SI).

    Raises:
        InputError: an unknown shape, too few or too many numbers, or one that is not a finite number.
    """
    from pincal.identification.kinds import Feature

    out = []
    for words in given or []:
        typed = f"--feature {' '.join(words)}"
        if len(words) < 2 or words[1] not in FEATURE_NUMBERS:
            raise InputError(f"{typed}: expected LABEL and a shape, one of {', '.join(FEATURE_NUMBERS)}")
        label, shape, counts, meaning = words[0], words[1], *FEATURE_NUMBERS[words[1]]
        try:
            v = np.array([float(w) for w in words[2:]])
        except ValueError:
            raise InputError(f"{typed}: expected numbers after {shape}: {meaning}") from None
        if len(v) not in counts or not np.all(np.isfinite(v)):
            raise InputError(f"{typed}: a {shape} takes {meaning}")
        if shape == "plane":
            side = v[6] if len(v) == 7 else DEFAULT_FACE_SIDE_MM
            out.append(Feature(label, shape, v[:3] * 1e-3, normal=v[3:6], extent=0.5 * side * 1e-3))
        else:
            out.append(Feature(label, shape, v[:3] * 1e-3, radius=v[3] * 1e-3 if shape == "sphere" else 0.0))
    return tuple(out)


def contact_lines(rows: Any, n: int) -> tuple[np.ndarray, list[str]]:
    """The ``n`` chosen configurations grouped by the feature they touch, and a comment line per feature.

    ``rows``: the kind's candidate rows at the chosen configurations, in their order. For rows
    without a reading the configurations are reordered by feature, a ball-bar placement's two
    ends consecutive and last; other kinds keep the order and get no line.
    """
    kind, candidate = rows.kind, np.asarray(rows.item_candidate)
    if not kind.measurements.features:
        return np.arange(n), []
    labels, targets = kind.measurements.target_labels, np.asarray(kind.measurements.targets)
    feature_of = targets[kind.layout.item_rows[:, 0]]
    first = np.full(n, len(labels))
    for c, f in zip(candidate.tolist(), feature_of.tolist(), strict=True):
        pair = kind.measurements.features[f].kind == "pair"
        first[c] = min(first[c], len(labels) if pair else f)
    units = np.arange(n) if rows.candidate_units is None else np.asarray(rows.candidate_units)
    order = np.lexsort((np.arange(n), units, first))
    row_of = np.argsort(order) + 1  # the written row of each configuration, from 1
    lines, bars = [], []
    for f, (label, feature) in enumerate(zip(labels, kind.measurements.features, strict=True)):
        mine = sorted(int(row_of[c]) for c in candidate[feature_of == f])
        if feature.kind == "pair":
            bars += [f"{r}-{r + 1}" for r in mine]
        elif mine:
            lines.append(f"feature {label} ({feature.describe()}): rows {', '.join(map(str, mine))}")
    if bars:
        length = kind.measurements.features[int(feature_of[-1])].length_m * 1e3
        lines.append(f"ball bar {length:g} mm, the two ends of one placement each: rows {', '.join(bars)}")
    return order, lines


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
        "sensor on the tool reading fixed targets: give --target), probe (a tool point touching features: give "
        "--feature, --ball-bar), ball-bar (pairs only: give --ball-bar) (default: base)",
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
        "--feature",
        nargs="+",
        action="append",
        metavar="LABEL SHAPE NUMBER",
        help="with --frame probe: a fixed feature the tool point will touch, in the base frame [mm] (repeatable): "
        "LABEL point X Y Z (a pivot); LABEL sphere X Y Z R (centre; R the tool point's distance from it: the "
        "sphere's radius plus the tip's); LABEL plane X Y Z NX NY NZ [SIDE] (a point on the face, its outward "
        "normal, the face's side, default 100); without --candidates, the candidates touch them (inverse kinematics)",
    )
    p.add_argument(
        "--ball-bar",
        type=float,
        metavar="L",
        help="with --frame probe or ball-bar: a ball bar of length L [mm] (the tool points of its two ends L apart); "
        "without --candidates, placements of it are planned, two consecutive configurations each",
    )
    p.add_argument(
        "--tool-point",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="with --frame probe or ball-bar: the tool point (the tip) in the tool frame [mm] (default: the tool "
        "frame's origin)",
    )
    p.add_argument(
        "--contact-tolerance",
        type=float,
        metavar="MM",
        help="with --frame probe or ball-bar and --candidates: a candidate touches a feature when the nominal model "
        "puts the tool point this close to it [mm] (default: 0.001, planned contacts; taught configurations: about "
        "the robot's error, e.g. 2)",
    )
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
