"""Speed of pincal's calibration, in one run: LM against scipy, stage times, scaling with poses.

All on SIMULATED TX60 campaigns (the embedded data's recipe: Table 2 truth, 0.010 mm / 0.003 deg
noise), error model poe42 (42 parameters), default settings:

1. pincal's LM (analytic Jacobian) against scipy.optimize.least_squares(method="lm") with a
   finite-difference Jacobian (jac="2-point", as FIGAROH does) and with pincal's analytic
   Jacobian, on the same weighted residuals from the same start (the nominal model);
2. the time of each stage of the default "igwo+lm" calibration;
3. scaling with 55, 110, 440 and 1760 identification poses.

Times are medians over repeats in this process; the ratios are what to compare across machines.

Usage: python scripts/benchmark.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import scipy
import scipy.optimize

from pincal.datasets import tx60
from pincal.error_model import Poe42
from pincal.identification import calibrate, levenberg_marquardt
from pincal.residuals import CalibrationProblem
from pincal.simulation import TX60_CAMPAIGN_BOX, TX60_CAMPAIGN_JOINT_RANGE_DEG, simulate_campaign, table2_truth
from pincal.tables import format_table

SIZES = (55, 110, 440, 1760)


def median_time(fn, repeats: int, *args, **kwargs):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn(*args, **kwargs)
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sizes", default=",".join(str(n) for n in SIZES), help="pose counts, comma separated")
    args = parser.parse_args()
    sizes = [int(n) for n in args.sizes.split(",")]
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}"
    )
    nominal = tx60()
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    big = simulate_campaign(
        nominal, table2_truth(nominal), max(sizes), seed=7, workspace=TX60_CAMPAIGN_BOX, joint_bounds=(-limits, limits)
    ).measurements
    em = Poe42(nominal)
    rows_lm, rows_stage = [], []
    for n in sizes:
        mset = big.subset(np.arange(n))
        problem = CalibrationProblem(em, mset)
        x0 = em.zero()
        t_ours, ours = median_time(levenberg_marquardt, args.repeats, problem.jacobian, problem.residuals, x0)
        t_fd, fd = median_time(
            scipy.optimize.least_squares, args.repeats, problem.residuals, x0, method="lm", jac="2-point"
        )
        t_an, an = median_time(
            scipy.optimize.least_squares, args.repeats, problem.residuals, x0, method="lm", jac=problem.jacobian_matrix
        )
        cost = [ours.cost, 2 * fd.cost, 2 * an.cost]  # scipy's cost is half the sum of squares
        rows_lm.append(
            [
                n,
                f"{t_ours * 1e3:.1f}",
                f"{t_fd * 1e3:.1f}",
                f"{t_an * 1e3:.1f}",
                f"{t_fd / t_ours:.1f}x",
                f"{t_an / t_ours:.1f}x",
                f"{(max(cost) - min(cost)) / min(cost):.1e}",
                f"{ours.n_jacobians}/{fd.nfev}/{an.nfev}",
            ]
        )
        runs = [calibrate(nominal, mset) for _ in range(args.repeats)]
        stage_ms = {k: np.median([r.stage(k).wall_time_s for r in runs]) * 1e3 for k in ("lm-probe", "igwo", "lm")}
        total_ms = np.median([r.total_time_s for r in runs]) * 1e3
        rows_stage.append(
            [
                n,
                *(f"{stage_ms[k]:.1f}" for k in stage_ms),
                f"{total_ms:.1f}",
                f"{runs[0].identification_after.acpe_mm:.4f}",
                runs[0].stage("igwo").note,
            ]
        )
    print(
        format_table(
            [
                "poses",
                "pincal LM [ms]",
                "scipy LM, FD jac [ms]",
                "scipy LM, pincal jac [ms]",
                "FD / pincal",
                "scipy-an / pincal",
                "cost spread",
                "jac evals (pincal/scipy-FD fev/scipy-an fev)",
            ],
            rows_lm,
            title="1. Levenberg-Marquardt from the nominal model, same residuals (poe42, k1 = 100 mm^2/rad^2)",
        )
    )
    print()
    print(
        format_table(
            [
                "poses",
                "lm-probe [ms]",
                "igwo [ms]",
                "lm [ms]",
                "calibrate() total [ms]",
                "ident ACPE [mm]",
                "igwo stop",
            ],
            rows_stage,
            title="2./3. Default igwo+lm calibration, median time per stage and scaling with the pose count",
        )
    )


if __name__ == "__main__":
    main()
