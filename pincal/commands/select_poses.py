"""``pincal select-poses``: choose k configurations to measure that maximise an observability index."""

from __future__ import annotations

import argparse

import numpy as np

from ..exceptions import InputError
from ..poe import PRISMATIC
from .common import add_robot_arguments, poe_from_arguments, seed_value


def cmd_select_poses(args: argparse.Namespace) -> int:
    """Select poses and write them as a joint CSV (degrees, mm for prismatic joints)."""
    from ..files import write_text_atomic
    from ..measurement_files import read_targets
    from ..output import check_output_file
    from ..pose_selection import select_poses

    out = check_output_file(args.out, args.force, (args.candidates,))
    poe, label = poe_from_arguments(args)
    if args.candidates:
        targets = read_targets(args.candidates, poe)
        if targets.joints is None:
            raise InputError(f"{args.candidates}: expected joint columns q1..q{poe.n_joints}, not poses")
        candidates, source = targets.joints, str(args.candidates)
    else:
        candidates = poe.random_configurations(args.n_candidates, np.random.default_rng(args.seed))
        source = f"{args.n_candidates} random configurations inside the joint limits (seed {args.seed})"
    selection = select_poses(
        poe, candidates, args.k, index=args.index, error_model=args.error_model, orientation=not args.position_only
    )
    o, r = selection.observability, selection.random_observability
    units = ["mm" if kind == PRISMATIC else "deg" for kind in poe.joint_kinds]
    scale = np.array([1e3 if u == "mm" else 180.0 / np.pi for u in units])
    lines = [
        f"# {args.k} poses selected by pincal select-poses from {source}",
        f"# robot {label}, chain {poe.base_frame} -> {poe.tool_frame}, error model {args.error_model}, "
        f"{'position-only' if args.position_only else 'full-pose'} measurements, maximising {args.index}",
        f"# observability (unit column scaling): selected O1 {o.O1:.6g} O4 {o.O4:.6g}; "
        f"a random set of the same size: O1 {r.O1:.6g} O4 {r.O4:.6g}",
        ",".join(f"q{i + 1}[{u}]" for i, u in enumerate(units)) + ",candidate",
    ]
    for idx, q in zip(selection.indices, selection.configurations, strict=True):
        lines.append(",".join(repr(float(x)) for x in q * scale) + f",{int(idx)}")
    write_text_atomic("\n".join(lines) + "\n", out)
    print(
        f"selected {args.k} of {len(candidates)} candidates in {selection.wall_time_s:.2f} s: "
        f"O1 {o.O1:.4g} (random set: {r.O1:.4g}), O4 {o.O4:.3g} (random set: {r.O4:.3g}); wrote {out}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``select-poses``."""
    p = sub.add_parser("select-poses", help="choose k configurations that maximise an observability index")
    add_robot_arguments(p)
    source = p.add_mutually_exclusive_group()
    source.add_argument(
        "--candidates", help="CSV of candidate configurations (joint columns q1..qn, units in brackets)"
    )
    source.add_argument(
        "--n-candidates", type=int, default=2000, help="random candidates inside the limits (default 2000)"
    )
    p.add_argument("--seed", type=seed_value, default=0, help="seed of the random candidates")
    p.add_argument("--k", type=int, required=True, help="number of poses to select")
    p.add_argument("--index", choices=["O1", "O4"], default="O1", help="index to maximise (default O1)")
    p.add_argument("--error-model", choices=["poe42", "revolute"], default="poe42")
    p.add_argument("--position-only", action="store_true", help="the tracker will measure points, not poses")
    p.add_argument("--out", required=True, help="output CSV of the selected configurations")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(func=cmd_select_poses)
