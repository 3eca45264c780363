"""pincal against the peer's published synthetic benchmark (FIGAROH), SIMULATED data.

The peer's setting (method.md section 13): a UR10 (example-robot-data, tool frame tool0) whose
every joint placement is off by up to +-2 mm and +-0.3 deg (uniform per axis), measured by a
tracker at an unknown place with a marker at an unknown point on the tool, 100 poses, noise
0.05 mm. The peer reports a model error of 0.054 mm (position only) and 0.020 mm (full pose)
against the noise-free truth, in about 0.4 s per solve.

Here, per seed: a random truth, a random tracker placement (any rotation, 1-3 m away), a marker
at a random point 50-100 mm from the tool origin given to pincal as the tool origin (unknown),
100 random poses inside the joint limits, Gaussian noise 0.05 mm per axis (and, by default,
0.01 deg per axis on orientations for full-pose rows, the order of a 6-DoF tracker probe; the peer
states only the 0.05 mm: ``--orientation-noise-deg 0`` reads it as noise on positions alone).
pincal calibrates in the tracker frame (``frame="tracker"``), residuals weighted by those sigmas.
Model error: mean distance between the calibrated and the true prediction of the marker, in the
tracker frame, over 1000 noise-free random configurations.
Time: the whole ``pincal.calibrate`` call (wall, median over the seeds), beside FIGAROH's
``solve()`` on the same data in the same process: the speed column is FIGAROH's median over
pincal's (without ``--peer``: the peer's published 0.4 s over pincal's). The first rows make the
solve FIGAROH makes (plain least squares, rigid); the last ones add pincal's defaults (the prior
and the compliance block chosen by cross-validation; the global stage).

If the peer is installed (``pip install figaroh``), ``--peer`` runs it on the same data in the same
process (scripts/_figaroh_runner.py).

``--summary`` prints one line (the README's): the position-only case, pincal's plain ``lm`` /
``revolute`` solve (the first row) beside FIGAROH's (with ``--peer``) and the published figures.

Usage: python scripts/benchmark_peer.py [--seeds 10] [--peer] [--summary]
"""

from __future__ import annotations

import argparse
import importlib.metadata
import importlib.util
import time

import numpy as np

from pincal import PoeModel, lie, load_robot
from pincal.identification import CalibrationSettings, calibrate
from pincal.identification.residuals import Weighting
from pincal.kinematics.tables import format_table
from pincal.measurements import MeasurementSet
from pincal.measurements.simulation import TrackerNoise, perturb_joint_placements, simulate_campaign

PEER = {"position": 0.054, "pose": 0.020, "time_s": 0.4}
NOISE = TrackerNoise(sigma_position_m=5e-5, sigma_orientation_rad=float(np.radians(0.01)))


def settings_for(noise: TrackerNoise) -> CalibrationSettings:
    """Residuals divided by the measurement sigmas (an orientation sigma of 0 is weighed as 1e-6 rad)."""
    return CalibrationSettings(
        weighting=Weighting(
            sigma_position_m=noise.sigma_position_m, sigma_orientation_rad=max(noise.sigma_orientation_rad, 1e-6)
        )
    )


SETTINGS = settings_for(NOISE)


def make_case(seed: int, full_pose: bool):
    """A truth, a tracker, a marker and 100 noisy measurements (tracker frame)."""
    rng = np.random.default_rng(seed)
    model = load_robot("ur10")
    nominal = PoeModel.from_pinocchio(model, "tool0")
    truth = PoeModel.from_pinocchio(perturb_joint_placements(model, rng), "tool0")
    direction = rng.normal(size=3)
    marker = direction / np.linalg.norm(direction) * rng.uniform(0.05, 0.10)
    X = np.eye(4)
    X[:3, :3] = lie.exp3(rng.normal(size=3) * 2.0)
    d = rng.normal(size=3)
    X[:3, 3] = d / np.linalg.norm(d) * rng.uniform(1.0, 3.0)
    noise = NOISE
    if full_pose:
        # The tracker measures the pose of a 6-DoF probe whose frame is the tool frame moved to the marker.
        probe = np.eye(4)
        probe[:3, 3] = marker
        truth_probe = truth.replace_kinematics(truth.twists, truth.tool_matrix @ probe)
        c = simulate_campaign(nominal, truth_probe, 100, seed=seed, noise=noise, orientation=True)
    else:
        c = simulate_campaign(nominal, truth, 100, seed=seed, noise=noise, orientation=False, tool_points=[marker])
    m = c.measurements
    rotations = None if m.rotations is None else X[:3, :3] @ m.rotations
    tracked = MeasurementSet(m.joints, lie.act(X, m.positions), rotations, targets=m.targets, source=m.source)
    return nominal, truth, marker, X, tracked


def model_error_mm(result, truth, marker, X, n: int = 1000) -> float:
    """Mean distance of the calibrated vs true marker prediction in the tracker frame [mm]."""
    Q = result.nominal.random_configurations(n, 12345)
    est_point = result.tool_points[0]
    est = lie.act(result.tracker, lie.act(result.model.forward(Q), est_point))
    true = lie.act(X, lie.act(truth.forward(Q), marker))
    return float(np.linalg.norm(est - true, axis=1).mean() * 1e3)


def solver_rows(full_pose: bool, solvers: list, seeds: int, peer) -> list[list]:
    """Per solver (and FIGAROH last, if ``peer``): data kind, name, model errors per seed [mm], median time [s]."""
    kind = "pose" if full_pose else "position"
    block = []
    for method, error_model, options, what in solvers:
        errors, times = [], []
        for seed in range(seeds):
            nominal, truth, marker, X, mset = make_case(seed, full_pose)
            t = time.perf_counter()
            r = calibrate(
                nominal,
                mset,
                method=method,
                error_model=error_model,
                frame="tracker",
                seed=seed,
                settings=SETTINGS,
                **options,
            )
            times.append(time.perf_counter() - t)
            errors.append(model_error_mm(r, truth, marker, X))
        block.append([kind, f"pincal {method}, {error_model} ({what})", errors, float(np.median(times))])
    if peer is not None:
        errors, times = [], []
        for seed in range(seeds):
            nominal, truth, marker, X, mset = make_case(seed, full_pose)
            err, dt = peer.run(nominal, truth, marker, X, mset, full_pose)
            errors.append(err)
            times.append(dt)
        block.append([kind, "FIGAROH solve() (same data, same process)", errors, float(np.median(times))])
    return block


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--peer", action="store_true", help="also run FIGAROH on the same data (if installed)")
    parser.add_argument(
        "--orientation-noise-deg",
        type=float,
        default=0.01,
        help="noise per axis on full-pose orientations [deg] (the peer states only its 0.05 mm; default 0.01)",
    )
    parser.add_argument("--summary", action="store_true", help="only the position-only summary line (the README's)")
    args = parser.parse_args()
    global NOISE, SETTINGS
    NOISE = TrackerNoise(sigma_position_m=5e-5, sigma_orientation_rad=float(np.radians(args.orientation_noise_deg)))
    SETTINGS = settings_for(NOISE)
    peer = None
    if args.peer:
        if importlib.util.find_spec("figaroh") is None:
            print("FIGAROH is not installed (pip install figaroh): comparing with its published numbers only")
        else:
            import _figaroh_runner as peer  # type: ignore[import-not-found]

            peer.SIGMA_POSITION_M = NOISE.sigma_position_m
            peer.SIGMA_ORIENTATION_RAD = max(NOISE.sigma_orientation_rad, 1e-6)
    # The solve FIGAROH makes (plain least squares, rigid) first, then pincal's own defaults.
    solvers = [
        ("lm", "revolute", {"prior": None, "compliance": None}, "plain: no prior, rigid"),
        ("lm", "poe42", {"prior": None, "compliance": None}, "plain: no prior, rigid"),
        ("lm", "revolute", {}, "prior and compliance by CV"),
        ("igwo+lm", "revolute", {}, "prior and compliance by CV"),
        ("igwo+lm", "poe42", {}, "prior and compliance by CV"),
    ]
    if args.summary:
        (_, _, errors, median), *figaroh = solver_rows(False, solvers[:1], args.seeds, peer)
        if figaroh:
            version = importlib.metadata.version("figaroh")
            theirs = f"FIGAROH {version}, same data: {np.mean(figaroh[0][2]):.4f} mm, {figaroh[0][3] * 1e3:.0f} ms"
        else:
            theirs = "FIGAROH not run here (--peer, pip install figaroh)"
        print(
            f"peer: FIGAROH's UR10 setting (scripts/benchmark_peer.py; SIMULATED, 100 poses, position only, "
            f"{args.seeds} seeds): model error {np.mean(errors):.4f} mm, {median * 1e3:.0f} ms per solve "
            f"(pincal lm, revolute, plain); {theirs}; published {PEER['position']:.3f} mm, ~{PEER['time_s']:g} s"
        )
        return
    rows = []
    for full_pose in (False, True):
        block = solver_rows(full_pose, solvers, args.seeds, peer)
        reference = block[-1][3] if peer is not None else PEER["time_s"]
        for kind_, name, errors, median in block:
            rows.append(
                [
                    kind_,
                    name,
                    f"{np.mean(errors):.4f}",
                    f"{np.max(errors):.4f}",
                    f"{median * 1e3:.1f}",
                    f"{PEER[kind_]:.3f}",
                    f"{reference / median:.1f}x",
                ]
            )
    print(
        format_table(
            [
                "data",
                "solver",
                "model error mean [mm]",
                "worst [mm]",
                "median time [ms]",
                "peer published [mm]",
                "speed vs FIGAROH here" if peer is not None else "speed vs peer's 0.4 s",
            ],
            rows,
            title=f"UR10, joint placements +-2 mm / +-0.3 deg, unknown tracker and marker, 100 poses, noise 0.05 mm "
            f"(full-pose orientations {args.orientation_noise_deg:g} deg); {args.seeds} seeds; SIMULATED",
        )
    )


if __name__ == "__main__":
    main()
