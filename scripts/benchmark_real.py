"""Real measurements: the ABB IRB 120 laser-tracker set of Wu et al. (2015), in both frames; the IRB 4600 ball set.

The data are NOT part of pincal (no licence to copy them): the script takes their folder, e.g.
``../shared/data/irb120`` (its README gives the source and protocol). 36 configurations x 3
reflectors identify; two test sets measure a further tool point (targets 4 and 5) that no
identification row shows. The protocol of the data's README: the test point's position at the
zero configuration is measured once, ``p_tool = (T G(0))^-1 p_home``, and then predicted
everywhere, ``p(q) = T G(q) p_tool`` (``G`` the calibrated model, ``T`` the device-from-base
transform: identity for rows given in the base frame, the estimate for rows in the device frame).

Two frames:

- **base**: the rows re-expressed in the robot's base frame with ``base_frame.json``;
- **tracker**: the rows as measured (device frame); the device-from-base transform is estimated.

Rows printed per frame (mean position error [mm], the data's own figure of merit):

- *nominal (registered)*: the nominal kinematics with the frame and reflector points fitted;
- *plain LM*: ``scipy.optimize.least_squares(method="lm")`` with finite differences over the 36
  twist coordinates, the 3 reflector points (and 6 frame coordinates), started from least-squares
  reflector points on the nominal model: the figure to beat (README of the data: 0.18 mm on the
  identification rows, 0.29 / 0.32 mm on the test sets);
- *pincal default*: ``pincal.calibrate`` with every default and no start values (error model,
  prior and the joint-compliance block chosen by cross-validation; the row names the choice);
- *pincal default, rigid*: the same with ``compliance=None`` (geometry only);
- further pincal variants with ``--variants`` (each error model with and without compliance, and
  the compliance block on a guess of the link masses instead of the model-free basis).

**IRB 4600, a scanner on the flange** (``--irb4600 DIR``, e.g. ``../shared/data/irb4600_ball``;
its README gives the source and the protocol): 64 configurations in which a scanner on the flange
reads the centre of one fixed sphere (``frame="hand"``: the mounting and the sphere's centre are
estimated with the kinematics, started from the mount drawing's values). Five random 42/22 splits
(``rng = numpy.random.default_rng(0)``, five ``rng.permutation(64)``, calibrate on ``perm[:42]``);
the figure of merit is the RMS distance of the held-out rows' predicted sphere centres to the
centre fitted on the calibration rows (``validation.after.rms_mm``). Rows: the nominal kinematics
(mounting and sphere fitted), plain least squares in pincal (``method="lm"``, no prior, rigid;
poe42 and revolute), ``pincal.calibrate`` with every default, and the default rigid (with
``--variants`` also the compliance block forced on). The README's
figures to beat: 1.163 mm nominal, 0.203 mm plain least squares.

``--summary`` prints one line for the IRB 120 (the README's): the test sets' mean error in the
base frame of the nominal model, pincal's default and plain LM.

Usage: python scripts/benchmark_real.py [IRB120_DIR] [--variants] [--irb4600 IRB4600_DIR] [--summary]
"""

from __future__ import annotations

import argparse
import json
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import scipy.optimize

import pincal
from pincal import lie
from pincal.identification.tracker import point_estimates
from pincal.kinematics.compliance import ComplianceSettings
from pincal.kinematics.poe import PoeModel
from pincal.kinematics.products import poe_forward
from pincal.kinematics.tables import format_table
from pincal.measurements import MeasurementSet

HOME = re.compile(r"zero configuration, same frame:\s*([-\d.eE+]+)\s+([-\d.eE+]+)\s+([-\d.eE+]+)\s*mm")


@dataclass(frozen=True)
class TestSet:
    """A test file: rows of one new tool point and that point's measurement at the zero configuration."""

    name: str
    rows: MeasurementSet
    home_m: np.ndarray  # (3,) in the rows' frame [m]


@dataclass(frozen=True)
class Campaign:
    """The IRB 120 data in one frame."""

    frame: str
    nominal: PoeModel
    identification: MeasurementSet
    tests: tuple[TestSet, ...]


def _home_of(path: Path) -> np.ndarray:
    for line in path.read_text(encoding="utf-8").splitlines():
        match = HOME.search(line)
        if match:
            return np.array([float(v) for v in match.groups()]) * 1e-3
    raise SystemExit(f"{path}: no 'zero configuration, same frame: X Y Z mm' comment (expected the README's format)")


def _to_base(mset: MeasurementSet, base_from_device: np.ndarray) -> MeasurementSet:
    return MeasurementSet(
        mset.joints,
        lie.act(base_from_device, mset.positions),
        targets=mset.targets,
        target_labels=mset.target_labels,
        joint_names=mset.joint_names,
        source=f"{mset.source} (re-expressed in the base frame with base_frame.json)",
        rows=mset.rows,
    )


def load_campaigns(folder: Path) -> tuple[Campaign, Campaign]:
    """The base-frame and the device-frame (tracker) campaigns of the data folder."""
    model = pincal.load_urdf(folder / "irb120_nominal.urdf")
    nominal = PoeModel.from_pinocchio(model, "flange", "base")
    ident = pincal.read_measurements(folder / "calibration.csv", nominal)
    tests = [(name, pincal.read_measurements(folder / f"{name}.csv", nominal)) for name in ("test1", "test2")]
    homes = {name: _home_of(folder / f"{name}.csv") for name, _ in tests}
    frame = json.loads((folder / "base_frame.json").read_text(encoding="utf-8"))
    device_from_base = np.eye(4)
    device_from_base[:3, :3] = np.array(frame["rotation_columns_are_base_axes"], dtype=float)
    device_from_base[:3, 3] = np.array(frame["origin_mm"], dtype=float) * 1e-3
    base_from_device = lie.inverse(device_from_base)
    tracker = Campaign("tracker", nominal, ident, tuple(TestSet(n, m, homes[n]) for n, m in tests))
    base = Campaign(
        "base",
        nominal,
        _to_base(ident, base_from_device),
        tuple(TestSet(n, _to_base(m, base_from_device), lie.act(base_from_device, homes[n])) for n, m in tests),
    )
    return base, tracker


def test_errors_mm(model: PoeModel, device_from_base: np.ndarray | None, test: TestSet) -> np.ndarray:
    """Per-row position error [mm] of the data's protocol: the new point from its home measurement."""
    X = np.eye(4) if device_from_base is None else np.asarray(device_from_base)
    home_pose = X @ model.forward(np.zeros((1, model.n_joints)))[0]
    p_tool = lie.act(lie.inverse(home_pose), test.home_m)
    predicted = lie.act(X @ model.forward(test.rows.joints), p_tool)
    return np.linalg.norm(test.rows.positions - predicted, axis=1) * 1e3


# ---------------------------------------------------------------------- the baseline
def plain_lm(campaign: Campaign) -> tuple[PoeModel, np.ndarray | None, float, float]:
    """Scipy's LM with finite differences over twist coordinates, points (and frame): the baseline.

    Returns the calibrated model, the device-from-base estimate (None in the base frame), the
    identification mean error [mm] and the wall time [s].
    """
    nominal, mset = campaign.nominal, campaign.identification
    labels = mset.used_labels
    index = mset.target_index(labels)
    n = nominal.n_joints
    tracker = campaign.frame == "tracker"
    X0 = np.eye(4)
    if tracker:
        X0, points0 = pincal.identification.tracker.initial_registration(nominal, mset)  # Kabsch + LS points
    else:
        points0 = point_estimates(nominal, mset)
    tool = nominal.tool_matrix

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        twists = x[: 6 * n].reshape(n, 6)
        points = x[6 * n : 6 * n + 3 * len(labels)].reshape(-1, 3)
        X = X0 @ lie.exp6(x[6 * n + 3 * len(labels) :]) if tracker else X0
        return twists, points, X

    def residuals(x: np.ndarray) -> np.ndarray:
        twists, points, X = unpack(x)
        y = lie.act(X, lie.act(poe_forward(twists, tool, mset.joints), points[index]))
        return ((mset.positions - y) * 1e3).ravel()

    x0 = np.concatenate([nominal.twists.ravel(), points0.ravel(), np.zeros(6 if tracker else 0)])
    t = time.perf_counter()
    sol = scipy.optimize.least_squares(residuals, x0, method="lm", x_scale="jac", max_nfev=20000)
    elapsed = time.perf_counter() - t
    twists, _, X = unpack(sol.x)
    model = nominal.replace_kinematics(twists, tool)
    ident_mm = float(np.linalg.norm(sol.fun.reshape(-1, 3), axis=1).mean())
    return model, (X if tracker else None), ident_mm, elapsed


# ---------------------------------------------------------------------- rows
def _row(name: str, ident_mm: float, model: PoeModel, X: np.ndarray | None, campaign: Campaign, t: float) -> list:
    tests = [float(test_errors_mm(model, X, test).mean()) for test in campaign.tests]
    return [name, f"{ident_mm:.3f}", *(f"{v:.3f}" for v in tests), f"{t:.3f}"]


def pincal_rows(campaign: Campaign, label: str, **kwargs) -> list[list]:
    """The nominal (registered) row and the calibrated row of one calibration (``nominal=``: another chain)."""
    nominal = kwargs.pop("nominal", campaign.nominal)
    t = time.perf_counter()
    result = pincal.calibrate(nominal, campaign.identification, frame=campaign.frame, **kwargs)
    elapsed = time.perf_counter() - t
    X_nominal = result.problem.state(result.nominal_parameters).get("tracker")
    rows = [
        _row("nominal (registered)", result.identification_before.acpe_mm, campaign.nominal, X_nominal, campaign, 0.0),
        _row(label, result.identification_after.acpe_mm, result.model, result.tracker, campaign, elapsed),
    ]
    return rows, result


#: A guess of the IRB 120's link masses [kg] and centres of mass in each joint's frame [m] (ABB
#: states about 25 kg for the arm, not per link): the "give the masses" alternative to the
#: model-free compliance basis.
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


VARIANTS = {
    "pincal poe42, plain": dict(error_model="poe42", prior=None, compliance=None),
    "pincal revolute, plain": dict(error_model="revolute", prior=None, compliance=None),
    "pincal poe42, plain + compliance": dict(error_model="poe42", prior=None, compliance=ComplianceSettings()),
    "pincal revolute, plain + compliance": dict(error_model="revolute", prior=None, compliance=ComplianceSettings()),
    "pincal revolute, plain + compliance j2, j3": dict(
        error_model="revolute", prior=None, compliance=ComplianceSettings(joints=("j2", "j3"))
    ),
    "pincal poe42, plain + compliance, guessed masses": dict(
        error_model="poe42", prior=None, compliance=ComplianceSettings(basis="torque"), masses=True
    ),
    "pincal revolute, plain + compliance, guessed masses": dict(
        error_model="revolute", prior=None, compliance=ComplianceSettings(basis="torque"), masses=True
    ),
}


# ---------------------------------------------------------------------- IRB 4600, a scanner on the flange
#: The mount drawing's scanner frame in the flange frame (the data's README): rotated 180 deg about
#: y, origin 370 mm along the flange's z axis.
IRB4600_MOUNT = np.array([[-1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, -1.0, 0.370], [0, 0, 0, 1.0]])

IRB4600_FITS = {
    "plain LM (pincal, poe42, no prior, rigid)": dict(method="lm", error_model="poe42", prior=None, compliance=None),
    "plain LM (pincal, revolute, no prior, rigid)": dict(
        method="lm", error_model="revolute", prior=None, compliance=None
    ),
    "pincal default": {},
    "pincal default, rigid": dict(compliance=None),
}
#: With ``--variants``: the compliance block forced on (the data's URDF has no inertias: the model-free basis).
IRB4600_VARIANTS = {
    "pincal default + compliance (forced)": dict(compliance=ComplianceSettings()),
    "pincal default + compliance q2, q3 (forced)": dict(compliance=ComplianceSettings(joints=("q2", "q3"))),
}


def irb4600_splits(mset: MeasurementSet, k: int = 5) -> list[tuple[MeasurementSet, MeasurementSet]]:
    """The README's splits: ``rng = default_rng(0)``, ``k`` permutations of the rows; 42 identify, 22 are held out."""
    rng = np.random.default_rng(0)
    splits = []
    for _ in range(k):
        perm = rng.permutation(len(mset))
        splits.append((mset.subset(np.sort(perm[:42])), mset.subset(np.sort(perm[42:]))))
    return splits


def irb4600_table(folder: Path, variants: bool = False) -> str:
    """The IRB 4600 rows (module docstring): held-out RMS [mm] per split and their mean (``variants``: and more)."""
    nominal = PoeModel.from_pinocchio(pincal.load_urdf(folder / "irb4600_nominal.urdf"), "flange", "base")
    data = pincal.read_measurements(folder / "ball_2021-04-26.csv", nominal)
    splits = irb4600_splits(data)
    nominal_row = "nominal (mounting and sphere fitted)"
    held_out: dict[str, list[float]] = {nominal_row: []}
    fit: dict[str, list[float]] = {nominal_row: []}
    times: dict[str, float] = {}
    notes = []
    for name, kwargs in {**IRB4600_FITS, **(IRB4600_VARIANTS if variants else {})}.items():
        held_out[name], fit[name], times[name] = [], [], 0.0
        for s, (ident, held) in enumerate(splits):
            t = time.perf_counter()
            result = pincal.calibrate(
                nominal, ident, frame="hand", sensor_pose=IRB4600_MOUNT, validation=held, **kwargs
            )
            times[name] += time.perf_counter() - t
            assert result.validation_before is not None and result.validation_after is not None
            held_out[name].append(result.validation_after.rms_mm)
            fit[name].append(result.identification_after.rms_mm)
            if len(held_out[nominal_row]) < len(splits):  # the same for every fit (the registered nominal start)
                held_out[nominal_row].append(result.validation_before.rms_mm)
                fit[nominal_row].append(result.identification_before.rms_mm)
            if not kwargs and result.selection is not None:
                notes.append(f"split {s + 1}: {result.selection.chosen.name}")
    headers = ["model", *(f"split {s + 1}" for s in range(len(splits))), "mean held-out", "mean fit", "time [s]"]
    table = [
        [
            name,
            *(f"{v:.3f}" for v in values),
            f"{np.mean(values):.3f}",
            f"{np.mean(fit[name]):.3f}",
            f"{times[name]:.1f}" if name in times else "",
        ]
        for name, values in held_out.items()
    ]
    title = (
        f"IRB 4600, a scanner on the flange reads one fixed sphere (REAL data, {len(data)} configurations): "
        "held-out RMS distance of the predicted sphere centre to the fitted one [mm], 5 random 42/22 splits"
    )
    text = format_table(headers, table, title=title)
    text += "\npincal default chose: " + "; ".join(notes)
    text += "\nthe data's README: nominal 1.163 mm, plain least squares (scipy, 36 axis coordinates) 0.203 mm"
    return text


def summary_line(base: Campaign) -> str:
    """The README's line: the test sets' mean error [mm] in the base frame, nominal, pincal's default, plain LM."""
    (nominal_row, default_row), result = pincal_rows(base, "pincal default")
    model, X, ident_mm, t = plain_lm(base)
    plain_row = _row("plain LM", ident_mm, model, X, base, t)
    chosen = f", chose {result.selection.chosen.name}" if result.selection is not None else ""
    ident = base.identification
    return (
        f"ABB IRB 120 (scripts/benchmark_real.py; REAL, {ident.n_configurations} configurations x {ident.n_targets} "
        f"reflectors, base frame), test sets 1 / 2 [mm]: nominal (registered) {' / '.join(nominal_row[2:4])}, "
        f"pincal's default {' / '.join(default_row[2:4])} ({float(default_row[4]):.2f} s{chosen}), "
        f"plain LM (scipy) {' / '.join(plain_row[2:4])}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path, nargs="?", help="the IRB 120 data folder (e.g. ../shared/data/irb120)")
    parser.add_argument("--variants", action="store_true", help="also print further pincal variants")
    parser.add_argument(
        "--irb4600", type=Path, metavar="DIR", help="the IRB 4600 ball data folder (e.g. ../shared/data/irb4600_ball)"
    )
    parser.add_argument("--summary", action="store_true", help="only the IRB 120 summary line (the README's)")
    args = parser.parse_args()
    if args.data is None and args.irb4600 is None:
        raise SystemExit("give the IRB 120 data folder, --irb4600 DIR, or both")
    if args.summary and (args.data is None or args.irb4600 is not None or args.variants):
        raise SystemExit("--summary takes the IRB 120 data folder alone (no --irb4600, no --variants)")
    if args.irb4600 is not None:
        if not (args.irb4600 / "ball_2021-04-26.csv").is_file():
            raise SystemExit(f"{args.irb4600}: no ball_2021-04-26.csv; give the IRB 4600 ball data folder")
        print(irb4600_table(args.irb4600, args.variants))
        print()
    if args.data is None:
        return
    if not (args.data / "calibration.csv").is_file():
        raise SystemExit(f"{args.data}: no calibration.csv; give the IRB 120 data folder")
    if args.summary:
        print(summary_line(load_campaigns(args.data)[0]))
        return
    headers = ["model", "ident mean [mm]", "test1 mean [mm]", "test2 mean [mm]", "time [s]"]
    print("REAL measurements: ABB IRB 120, Wu et al. (2015); mean position error [mm]")
    for campaign in load_campaigns(args.data):
        (nominal_row, default_row), result = pincal_rows(campaign, "pincal default")
        if result.selection is not None:
            default_row[0] = f"pincal default ({result.selection.chosen.name})"
        model, X, ident_mm, t = plain_lm(campaign)
        rows = [nominal_row, _row("plain LM (scipy, FD)", ident_mm, model, X, campaign, t), default_row]
        rows.append(pincal_rows(campaign, "pincal default, rigid", compliance=None)[0][1])
        if args.variants:
            for name, kwargs in VARIANTS.items():
                kwargs = dict(kwargs)
                if kwargs.pop("masses", False):
                    kwargs["nominal"] = with_guessed_masses(campaign.nominal)
                rows.append(pincal_rows(campaign, name, **kwargs)[0][1])
        n_id = len(campaign.identification)
        title = (
            f"{campaign.frame} frame: {campaign.identification.n_configurations} configurations x "
            f"{campaign.identification.n_targets} reflectors ({n_id} rows) identify; "
            + ", ".join(f"{t.name}: {len(t.rows)} rows" for t in campaign.tests)
        )
        print(format_table(headers, rows, title=title))
        for warning in result.warnings:
            print(f"  pincal default: {warning}")
        print()


if __name__ == "__main__":
    main()
