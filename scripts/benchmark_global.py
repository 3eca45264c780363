"""Does the global stage earn its place? Success rates on hard truths and GWO vs IGWO (SIMULATED data).

Part 1. Hard truths (pincal.measurements.simulation.hard_truth: 10x the paper's Table 2 errors with random
signs, joint zero offsets up to +-2 deg, tool offset errors up to 20 mm), >= 20 seeds, 160 poses
simulated like the embedded campaign, 110/50 split. Success: validation ACPE <= 2x the noise
floor (the truth model's validation ACPE). Compared: LM alone, pincal's IGWO+LM (LM probe,
seeded pack, early stop), the paper's plain IGWO+LM (random pack, full budget, then LM), GWO+LM.

Part 2. Larger joint offsets (5 to 45 deg): where does LM alone break, and does IGWO+LM help?

Part 3. GWO against IGWO at equal evaluations (unseeded packs, same size and budget) on the
embedded data, for both C variants and both IGWO inertia readings: the defaults are chosen here.

Usage: python scripts/benchmark_global.py [--seeds 20] [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from pincal.identification import CalibrationSettings, PackSettings, calibrate
from pincal.identification.gwo import GreyWolfOptimizer
from pincal.identification.igwo import ImprovedGreyWolfOptimizer
from pincal.identification.metrics import evaluate
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.settings import SearchBox
from pincal.kinematics.error_model import Poe42
from pincal.kinematics.tables import format_table
from pincal.measurements.datasets import load_default, tx60
from pincal.measurements.simulation import (
    TX60_CAMPAIGN_BOX,
    TX60_CAMPAIGN_JOINT_RANGE_DEG,
    hard_truth,
    simulate_campaign,
)

LIMITS = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)


def campaign(nominal, truth, seed):
    c = simulate_campaign(
        nominal, truth, 160, seed=1000 + seed, workspace=TX60_CAMPAIGN_BOX, joint_bounds=(-LIMITS, LIMITS)
    )
    ident, valid = c.measurements.split(110, seed=seed)
    return ident, valid, evaluate(truth, valid).acpe_mm


def methods(seed: int):
    default = CalibrationSettings()
    plain = dataclasses.replace(default, seed_with_lm=False)
    wide = dataclasses.replace(default, box=SearchBox(angle_rad=0.05, length_m=0.05))
    # The seeded pack's earlier settings: 15 stalled iterations, the fitness on every configuration.
    thorough = dataclasses.replace(
        default, pack=dataclasses.replace(default.pack, patience=15), seeded_configurations=None
    )
    return {
        "LM alone": ("lm", default),
        "IGWO+LM (pincal)": ("igwo+lm", default),
        "IGWO+LM (pincal, patience 15, all rows)": ("igwo+lm", thorough),
        "IGWO+LM (paper, plain)": ("igwo+lm", plain),
        "IGWO+LM (plain, 10x box)": ("igwo+lm", dataclasses.replace(wide, seed_with_lm=False)),
        "GWO+LM (pincal)": ("gwo+lm", default),
    }


def part1(nominal, seeds: int, offset_deg: float = 2.0, label: str = "") -> dict[str, list[float]]:
    ratios: dict[str, list[float]] = {}
    times: dict[str, list[float]] = {}
    for seed in range(seeds):
        truth = hard_truth(nominal, seed, offset_rad=np.radians(offset_deg))
        ident, valid, floor = campaign(nominal, truth, seed)
        for name, (method, settings) in methods(seed).items():
            t = time.perf_counter()
            r = calibrate(nominal, ident, method=method, seed=seed, validation=valid, settings=settings)
            times.setdefault(name, []).append(time.perf_counter() - t)
            ratios.setdefault(name, []).append(r.validation_after.acpe_mm / floor)
    rows = []
    for name, rs in ratios.items():
        rs = np.array(rs)
        rows.append(
            [
                name,
                f"{np.mean(rs <= 2.0) * 100:.0f} %",
                f"{np.median(rs):.3f}",
                f"{rs.max():.3g}",
                f"{np.median(times[name]):.3f}",
            ]
        )
    print(
        format_table(
            ["method", "success", "median ratio", "worst ratio", "median time [s]"],
            rows,
            title=f"{label}: {seeds} hard truths (10x Table 2, joint offsets up to +-{offset_deg:g} deg, "
            "tool +-20 mm), SIMULATED; ratio = validation ACPE / noise floor; success: ratio <= 2",
        )
    )
    lm, two = np.array(ratios["LM alone"]), np.array(ratios["IGWO+LM (pincal)"])
    print(
        f"    IGWO+LM (pincal) worse than LM alone on validation by > 1 %: {int(np.sum(two > lm * 1.01))} of {seeds}; "
        f"better by > 1 %: {int(np.sum(two < lm / 1.01))}"
    )
    return ratios


def part3(seeds: int, budget: tuple[int, int]):
    nominal, mset = load_default()
    ident, _ = mset.split(110, seed=0)
    problem = CalibrationProblem(Poe42(nominal), ident)
    lower, upper = SearchBox().bounds(problem.param_units)
    n_wolves, n_iter = budget
    rows = []
    finals = {}
    for label, cls, c_variant, inertia in [
        ("GWO, C = 2r", GreyWolfOptimizer, "2r", "eberhart-shi"),
        ("GWO, C = 2ar (as printed)", GreyWolfOptimizer, "2ar", "eberhart-shi"),
        ("IGWO, C = 2r, w = 0.5 + rand/2", ImprovedGreyWolfOptimizer, "2r", "eberhart-shi"),
        ("IGWO, C = 2ar, w = 0.5 + rand/2", ImprovedGreyWolfOptimizer, "2ar", "eberhart-shi"),
        ("IGWO, C = 2r, w = 0.5 + rand (as printed)", ImprovedGreyWolfOptimizer, "2r", "paper"),
        ("IGWO, C = 2ar, w = 0.5 + rand (as printed)", ImprovedGreyWolfOptimizer, "2ar", "paper"),
    ]:
        settings = PackSettings(n_wolves=n_wolves, n_iterations=n_iter, c_variant=c_variant, inertia=inertia)
        f = [
            cls(settings, seed=s).minimize(problem.fitness, lower, upper, problem.zero()[None]).fitness
            for s in range(seeds)
        ]
        finals[label] = np.array(f)
        rows.append([label, f"{np.mean(f):.2f}", f"{np.median(f):.2f}", f"{np.min(f):.2f}", f"{np.max(f):.2f}"])
    f0 = float(problem.fitness(problem.error_model.zero()))
    print(
        format_table(
            ["optimizer", "mean", "median", "best", "worst"],
            rows,
            title=f"Part 3: final eq. 13 fitness [mm-equivalent] at equal evaluations "
            f"({n_wolves} wolves x {n_iter} iterations, unseeded, {seeds} seeds), embedded SIMULATED data; "
            f"nominal fitness {f0:.2f}",
        )
    )
    return finals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=None, help="hard truths per part (default: 20, 3 with --quick)")
    parser.add_argument("--quick", action="store_true", help="fewer seeds and one offset (a smoke run)")
    args = parser.parse_args()
    seeds = args.seeds if args.seeds is not None else (3 if args.quick else 20)
    nominal = tx60()
    part1(nominal, seeds, 2.0, "Part 1")
    print()
    for offset in [5.0, 10.0, 20.0, 45.0][: 1 if args.quick else 4]:
        part1(nominal, seeds if args.quick else max(3, seeds // 2), offset, f"Part 2 (offsets {offset:g} deg)")
        print()
    part3(seeds, (10, 10) if args.quick else (30, 100))


if __name__ == "__main__":
    main()
