"""Speed of pincal's calibration, in one run: LM against scipy, stage times, scaling with poses.

All on SIMULATED TX60 campaigns (the embedded data's recipe: Table 2 truth, 0.010 mm / 0.003 deg
noise), error model poe42 (42 parameters), default settings:

0. the default calibration (cross-validated error model, prior and compliance, IGWO + LM) against
   a plain LM fit (poe42, rigid, no prior: ``method="lm", error_model="poe42", prior=None,
   compliance=None``) on the embedded data's 110 identification poses, alternated in this
   process: the median wall time, the least CPU time, and their ratio (the default's cost);
1. pincal's LM (analytic Jacobian) against scipy.optimize.least_squares(method="lm") with a
   finite-difference Jacobian (jac="2-point", as FIGAROH does) and with pincal's analytic
   Jacobian, on the same weighted residuals from the same start (the nominal model);
2. the time of each stage of the default "igwo+lm" calibration;
3. scaling with 55, 110, 440 and 1760 identification poses.

Times are medians over repeats in this process; the ratios are what to compare across machines.

``--busy`` runs instead the benchmark of a busy machine (pincal.threads): with one other process
spinning on a core, (a) one 660 x 42 J^T J and (b) the default calibration of the embedded data
(110 identification poses), each on pincal's default single BLAS thread and on the BLAS's own
thread count; it asserts that the default calibration under the busy process stays within 1.5x
of its quiet time. Then (c) the cost of the default calibration for 110 ... 7040 poses, with the
time of each stage (the global stage's fitness runs on at most 440 sampled configurations) and
the process's CPU time (on one thread, the work itself; the wall time adds the machine's other load).

``--summary`` runs section 0 only and prints one line (the README's main figures).

Usage: python scripts/benchmark.py [--repeats 5] [--busy] [--summary]
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import subprocess
import sys
import time

import numpy as np
import scipy
import scipy.optimize

from pincal.identification import calibrate, levenberg_marquardt
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.error_model import Poe42
from pincal.kinematics.tables import format_table
from pincal.measurements.datasets import load_default, tx60
from pincal.measurements.simulation import (
    TX60_CAMPAIGN_BOX,
    TX60_CAMPAIGN_JOINT_RANGE_DEG,
    simulate_campaign,
    table2_truth,
)
from pincal.threads import blas_threads

SIZES = (55, 110, 440, 1760)


def default_against_plain(repeats: int, summary: bool = False) -> None:
    """Section 0: the default calibration and a plain LM fit of the embedded data, alternated.

    ``summary``: only the summary line (the README's), not the table.
    """
    nominal, data = load_default()
    ident, valid = data.split(110, seed=0)
    plain = dict(method="lm", error_model="poe42", prior=None, compliance=None)
    calibrate(nominal, ident, validation=valid)  # warm caches
    walls: dict[str, list[float]] = {"default": [], "plain": []}
    cpus: dict[str, list[float]] = {"default": [], "plain": []}
    results = {}
    load = os.getloadavg()[0]
    for _ in range(max(repeats, 7)):
        for name, kwargs in (("default", {}), ("plain", plain)):
            t, c = time.perf_counter(), time.process_time()
            results[name] = calibrate(nominal, ident, validation=valid, **kwargs)
            walls[name].append(time.perf_counter() - t)
            cpus[name].append(time.process_time() - c)
    rows = []
    for name in ("plain", "default"):
        r = results[name]
        choice = "-" if r.selection is None else r.selection.chosen.name
        rows.append(
            [
                "plain LM (poe42, rigid, no prior)" if name == "plain" else "pincal default (igwo+lm, auto)",
                f"{np.median(walls[name]) * 1e3:.1f}",
                f"{min(cpus[name]) * 1e3:.1f}",
                f"{r.validation_after.acpe_mm:.4f}",
                choice,
            ]
        )
    ratio_wall = np.median(walls["default"]) / np.median(walls["plain"])
    ratio_cpu = min(cpus["default"]) / min(cpus["plain"])
    if summary:
        print(
            f"speed (scripts/benchmark.py; embedded SIMULATED TX60 data, 110 poses): pincal's default calibration "
            f"{np.median(walls['default']) * 1e3:.0f} ms, a plain LM fit {np.median(walls['plain']) * 1e3:.0f} ms "
            f"({ratio_wall:.2f}x; medians of {len(walls['plain'])} alternated runs)"
        )
        return
    print(
        format_table(
            ["calibration", "median wall [ms]", "least CPU [ms]", "valid ACPE [mm]", "chosen"],
            rows,
            title=(
                f"0. The default against a plain LM fit, embedded SIMULATED data (110 / 50 poses), "
                f"{len(walls['plain'])} alternated runs, load average {load:.2f} on {os.cpu_count()} cores"
            ),
        )
    )
    print(f"default / plain: {ratio_wall:.2f}x (median wall), {ratio_cpu:.2f}x (least CPU)")
    print()


def median_time(fn, repeats: int, *args, **kwargs):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn(*args, **kwargs)
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


BUSY_SIZES = (110, 440, 1760, 7040)
BUSY_RATIO_LIMIT = 1.5  # the default calibration under a busy process, relative to its quiet time


class BusyProcess:
    """One other process spinning on a core, paused (SIGSTOP) and resumed (SIGCONT) by its own handle.

    Quiet and busy runs alternate, so that a drift in the machine's other load (this benchmark
    may not be alone on the machine) falls on both alike.
    """

    def __init__(self) -> None:
        self.process = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        time.sleep(0.3)  # let it start
        self.pause()

    def pause(self) -> None:
        """Stop the spinner (the machine is quiet again)."""
        self.process.send_signal(signal.SIGSTOP)

    def resume(self) -> None:
        """Let the spinner run."""
        self.process.send_signal(signal.SIGCONT)
        time.sleep(0.05)

    def close(self) -> None:
        """End the spinner."""
        self.process.send_signal(signal.SIGCONT)
        self.process.terminate()
        self.process.wait()


def busy_benchmark(repeats: int, sizes: list[int], check: bool = True) -> None:
    poe, data = load_default()
    identification, validation = data.split(110, seed=0)
    J = np.random.default_rng(0).normal(size=(660, 42))

    def product() -> np.ndarray:
        return J.T @ J

    def calibration() -> object:
        return calibrate(poe, identification, validation=validation)

    def reference() -> int:  # pure Python on one core: how much of a core this process gets
        return sum(i * i for i in range(2_000_000))

    cases = {
        "J^T J 660x42 [ms], 1 thread (default)": (product, 1, 200, 1e3),
        "J^T J 660x42 [ms], BLAS's own threads": (product, None, 200, 1e3),
        "calibrate() 110 poses [s], 1 thread (default)": (calibration, 1, 1, 1.0),
        "calibrate() 110 poses [s], BLAS's own threads": (calibration, None, 1, 1.0),
    }
    load_before = os.getloadavg()[0]
    calibration()  # warm up
    quiet: dict[str, list[float]] = {k: [] for k in ("reference: pure-Python loop [s] (no BLAS)", *cases)}
    busy: dict[str, list[float]] = {k: [] for k in ("reference: pure-Python loop [s] (no BLAS)", *cases)}
    ref_key = "reference: pure-Python loop [s] (no BLAS)"
    key = "calibrate() 110 poses [s], 1 thread (default)"
    normalised: list[float] = []
    spinner = BusyProcess()
    try:
        for _ in range(repeats):
            for case, (fn, threads, reps, scale) in cases.items():
                with blas_threads(threads):
                    # the reference right before each case, in the same state: the share of a
                    # core this process gets at that moment
                    q_ref, q = median_time(reference, 1)[0], median_time(fn, reps)[0] * scale
                    spinner.resume()
                    b_ref, b = median_time(reference, 1)[0], median_time(fn, reps)[0] * scale
                    spinner.pause()
                quiet[case].append(q)
                busy[case].append(b)
                quiet[ref_key].append(q_ref)
                busy[ref_key].append(b_ref)
                if case == key:
                    normalised.append((b / q) / max(b_ref / q_ref, 1.0))
    finally:
        spinner.close()
    quiet_m = {k: float(np.median(v)) for k, v in quiet.items()}
    busy_m = {k: float(np.median(v)) for k, v in busy.items()}
    rows = [[k, f"{quiet_m[k]:.3f}", f"{busy_m[k]:.3f}", f"{busy_m[k] / quiet_m[k]:.2f}x"] for k in quiet]
    print(
        format_table(
            ["", "quiet", "one busy process", "busy / quiet"],
            rows,
            title="a./b. One busy process: BLAS threads and the default calibration (SIMULATED data; "
            f"medians of {repeats} alternating quiet/busy runs)",
        )
    )
    raw = busy_m[key] / quiet_m[key]
    # On a machine that other work already loads, the busy process also takes CPU time from this
    # one, single-threaded or not; the reference loop, timed just before each run in the same
    # state, measures that share, and each run's ratio is taken against it (on an otherwise idle
    # machine the reference ratio is ~1 and changes nothing).
    ratio = float(np.median(normalised))
    print(f"load average before: {load_before:.2f} on {os.cpu_count()} cores")
    print(
        f"default calibration, busy / quiet: {raw:.2f}x; against the reference loop run beside it: "
        f"{ratio:.2f}x (median of {repeats}; limit {BUSY_RATIO_LIMIT}x)"
    )
    print()
    nominal = tx60()
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    big = simulate_campaign(
        nominal, table2_truth(nominal), max(sizes), seed=7, workspace=TX60_CAMPAIGN_BOX, joint_bounds=(-limits, limits)
    ).measurements
    rows = []
    for n in sizes:
        mset = big.subset(np.arange(n))
        runs, cpu = [], []
        for _ in range(repeats):
            start = time.process_time()
            runs.append(calibrate(nominal, mset))
            cpu.append(time.process_time() - start)
        stage_s = {k: np.median([r.stage(k).wall_time_s for r in runs]) for k in ("lm-probe", "igwo", "lm")}
        total = float(np.median([r.total_time_s for r in runs]))
        rows.append(
            [
                n,
                *(f"{stage_s[k]:.3f}" for k in stage_s),
                f"{total:.3f}",
                f"{float(np.median(cpu)):.3f}",
                f"{total / n * 1e3:.3f}",
                runs[0].stage("igwo").note,
            ]
        )
    print(
        format_table(
            [
                "poses",
                "lm-probe [s]",
                "igwo [s]",
                "lm [s]",
                "calibrate() total [s]",
                "CPU time [s]",
                "per pose [ms]",
                "igwo",
            ],
            rows,
            title="c. Default calibration against the pose count (SIMULATED TX60 campaigns, one BLAS thread)",
        )
    )
    if check:
        assert ratio <= BUSY_RATIO_LIMIT, f"the default calibration took {ratio:.2f}x its quiet time when busy"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sizes", default=None, help="pose counts, comma separated")
    parser.add_argument("--busy", action="store_true", help="the busy-machine benchmark and the cost against poses")
    parser.add_argument(
        "--no-check", action="store_true", help="with --busy: print the figures without asserting the ratio"
    )
    parser.add_argument("--summary", action="store_true", help="only section 0's summary line (the README's)")
    args = parser.parse_args()
    if args.summary:
        default_against_plain(args.repeats, summary=True)
        return
    sizes = [int(n) for n in args.sizes.split(",")] if args.sizes else list(BUSY_SIZES if args.busy else SIZES)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}"
    )
    if args.busy:
        busy_benchmark(args.repeats, sizes, check=not args.no_check)
        return
    default_against_plain(args.repeats)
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
