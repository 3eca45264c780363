"""Reproduce the experiments of Qiao et al. (2024) on pincal's embedded data (SIMULATED).

The paper calibrated a real TX60; pincal's embedded campaign is simulated from the paper's
own Table 2 errors (see pincal/datasets.py), so the numbers below compare methods on the same
kind of robot and error, not on the paper's measurements.

(a) nominal, GWO, IGWO, LM, IGWO+LM: identification and validation ACPE/ACAE beside the paper's;
(b) five random 110/50 splits: observability indices (paper Table 3) and before/after per split;
(c) the identified errors in the paper's Table 2 layout beside the simulation truth;
(d) PNG plots: per-method bars (Figs. 4-5), per-pose errors, GWO vs IGWO convergence.

The last line is the summary the README shows; ``--summary`` prints only it (one IGWO+LM fit).

Usage: python scripts/reproduce_paper.py [--out DIR] [--seed S] [--summary]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from pincal.identification import CalibrationSettings, calibrate
from pincal.identification.metrics import evaluate
from pincal.kinematics.error_model import Poe42
from pincal.kinematics.tables import format_table
from pincal.measurements.datasets import DEFAULT_DATA_FILE, default_campaign, load_default
from pincal.measurements.simulation import TABLE2
from pincal.view.plots import plot_convergence, plot_method_bars, plot_pose_errors

# method.md section 11: (ACPE mm, ACAE deg) on the paper's real data.
PAPER = {
    "nominal": {"identification": (0.648, 0.212), "validation": (0.646, 0.212)},
    "gwo": {"identification": (0.580, 0.166), "validation": (0.587, 0.217)},
    "igwo": {"identification": (0.414, 0.114), "validation": (0.457, 0.166)},
    "lm": {"identification": None, "validation": (0.264, 0.068)},
    "igwo+lm": {"identification": None, "validation": (0.237, 0.063)},
}
# Paper Table 3, observability of its five splits (scaling not stated).
PAPER_TABLE3 = {"O1": 2.93, "O2": 1.4e-6, "O3": 0.011, "O4": 1.5e-8, "O5": 220.0}


def fmt(pair: tuple[float, float | None] | None) -> list[str]:
    if pair is None:
        return ["-", "-"]
    return [f"{pair[0]:.4f}", "-" if pair[1] is None else f"{pair[1]:.4f}"]


def stats_pair(s) -> tuple[float, float | None]:
    return (s.acpe_mm, s.acae_deg)


def part_a(nominal, ident, valid, truth, seed, out):
    """Methods side by side; the plain GWO/IGWO rows use the paper's unseeded pack (full budget)."""
    settings = CalibrationSettings()
    results = {}
    timings = {}
    for method in ["gwo", "igwo", "lm", "igwo+lm"]:
        t = time.perf_counter()
        results[method] = calibrate(nominal, ident, method=method, seed=seed, validation=valid, settings=settings)
        timings[method] = time.perf_counter() - t
    floor = (evaluate(truth, ident), evaluate(truth, valid))
    any_result = results["lm"]
    rows = [
        [
            "nominal",
            *fmt(stats_pair(any_result.identification_before)),
            *fmt(stats_pair(any_result.validation_before)),
            *fmt(PAPER["nominal"]["identification"]),
            *fmt(PAPER["nominal"]["validation"]),
            "",
        ],
    ]
    for method, r in results.items():
        rows.append(
            [
                method,
                *fmt(stats_pair(r.identification_after)),
                *fmt(stats_pair(r.validation_after)),
                *fmt(PAPER[method]["identification"]),
                *fmt(PAPER[method]["validation"]),
                f"{timings[method]:.3f}",
            ]
        )
    rows.append(["truth (noise floor)", *fmt(stats_pair(floor[0])), *fmt(stats_pair(floor[1])), "", "", "", "", ""])
    headers = [
        "method",
        "id ACPE",
        "id ACAE",
        "va ACPE",
        "va ACAE",
        "paper id ACPE",
        "paper id ACAE",
        "paper va ACPE",
        "paper va ACAE",
        "time [s]",
    ]
    print(
        format_table(
            headers,
            rows,
            title="(a) methods, SIMULATED embedded TX60 data, 110/50 split "
            f"(seed {seed}); mm and deg; paper: real TX60",
        )
    )
    print(
        f"    IGWO+LM validation ACPE / noise floor = "
        f"{results['igwo+lm'].validation_after.acpe_mm / floor[1].acpe_mm:.3f}"
    )
    values = {"nominal": stats_pair(any_result.validation_before)}
    values.update({m: stats_pair(r.validation_after) for m, r in results.items()})
    reference = {m: PAPER[m]["validation"] for m in PAPER}
    plot_method_bars(
        values,
        out / "methods_validation.png",
        "Validation errors per method: pincal on SIMULATED TX60 data vs the paper's real TX60",
        reference=reference,
        reference_label="paper (real TX60)",
    )
    plot_pose_errors(results["igwo+lm"], out / "pose_errors_validation.png")
    return results, floor


def summary_line(result, floor) -> str:
    """The README's line: validation ACPE of the nominal model and of the default IGWO+LM, the floor, the paper's."""
    before, after = result.validation_before.acpe_mm, result.validation_after.acpe_mm
    paper_before, paper_after = PAPER["nominal"]["validation"][0], PAPER["igwo+lm"]["validation"][0]
    return (
        f"the paper's experiment (scripts/reproduce_paper.py; SIMULATED TX60, 110/50 poses): validation ACPE "
        f"{before:.4f} mm nominal, {after:.4f} mm pincal's default IGWO+LM ({after / floor.acpe_mm:.2f}x the noise "
        f"floor); paper, real TX60: {paper_before:.3f} -> {paper_after:.3f} mm"
    )


def part_b(nominal, mset, seed):
    """Five random 110/50 splits: observability and before/after."""
    rows, obs_rows, summary = [], [], []
    for k, (ident, valid) in enumerate(mset.random_splits(5, 110, seed=seed)):
        r = calibrate(nominal, ident, seed=seed + k, validation=valid)
        o = r.observability
        obs_rows.append([k + 1, f"{o.O1:.4g}", f"{o.O2:.3e}", f"{o.O3:.4g}", f"{o.O4:.3e}", f"{o.O5:.4g}", o.rank])
        rows.append(
            [
                k + 1,
                *fmt(stats_pair(r.identification_before)),
                *fmt(stats_pair(r.identification_after)),
                *fmt(stats_pair(r.validation_before)),
                *fmt(stats_pair(r.validation_after)),
            ]
        )
        summary.append({"split": k + 1, "observability": o.to_dict(), "report": r.report()})
    obs_rows.append(["paper", *(f"{PAPER_TABLE3[k]:.3g}" for k in ("O1", "O2", "O3", "O4", "O5")), 42])
    print(
        format_table(
            ["split", "O1", "O2", "O3", "O4", "O5", "rank"],
            obs_rows,
            title="(b) observability of five random splits, poe42, unit column scaling (paper: scaling not stated)",
        )
    )
    print(
        format_table(
            [
                "split",
                "id before ACPE",
                "ACAE",
                "id after ACPE",
                "ACAE",
                "va before ACPE",
                "ACAE",
                "va after ACPE",
                "ACAE",
            ],
            rows,
            title="    before/after per split (IGWO+LM), mm and deg, SIMULATED data",
        )
    )
    return summary


def part_c(result, truth_table):
    print(result.paper_table_text(truth=truth_table))
    err = result.paper_table() - truth_table
    print(
        f"    largest difference to the truth: {np.abs(err[:3]).max():.2e} rad (w rows), "
        f"{np.abs(err[3:]).max():.4f} mm (v rows)"
    )


def part_d(nominal, ident, seed, out):
    """GWO vs IGWO convergence from the paper's unseeded pack, both inertia readings."""
    settings = CalibrationSettings()
    histories = {}
    for label, method, pack in [
        ("GWO", "gwo", settings.pack),
        ("IGWO, w = 0.5 + rand/2 (default)", "igwo", settings.pack),
        ("IGWO, w = 0.5 + rand (as printed)", "igwo", dataclasses.replace(settings.pack, inertia="paper")),
    ]:
        r = calibrate(nominal, ident, method=method, seed=seed, settings=dataclasses.replace(settings, pack=pack))
        histories[label] = r.stages[0].history
    plot_convergence(
        histories,
        out / "convergence_gwo_igwo.png",
        title="Global stage convergence, SIMULATED TX60 data (30 wolves, unseeded pack)",
    )
    for label, h in histories.items():
        print(f"(d) {label}: fitness {h[0]:.2f} -> {h[-1]:.2f} after {len(h) - 1} iterations")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/reproduce_paper"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--summary", action="store_true", help="only the summary line (IGWO+LM; writes nothing)")
    args = parser.parse_args()
    nominal, mset = load_default()
    truth = default_campaign(nominal).truth
    ident, valid = mset.split(110, seed=args.seed)
    if args.summary:
        result = calibrate(nominal, ident, method="igwo+lm", seed=args.seed, validation=valid)
        print(summary_line(result, evaluate(truth, valid)))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    # the file by its name: its path depends on where pincal is installed (the docs show this output)
    print(f"data: SIMULATED, {DEFAULT_DATA_FILE} embedded in pincal ({len(mset)} rows; load_default())\n")
    results, floor = part_a(nominal, ident, valid, truth, args.seed, args.out)
    print()
    summary = part_b(nominal, mset, args.seed)
    print()
    part_c(results["igwo+lm"], TABLE2)
    truth_check = Poe42(nominal).to_paper_table(Poe42(nominal).parameters_of(truth))
    assert np.allclose(truth_check, TABLE2)
    print()
    part_d(nominal, ident, args.seed, args.out)
    (args.out / "reproduce_paper.json").write_text(
        json.dumps({"part_a": {m: r.report() for m, r in results.items()}, "part_b": summary}, indent=1)
    )
    print(
        f"\nwrote {args.out}/: methods_validation.png, pose_errors_validation.png, convergence_gwo_igwo.png, "
        "reproduce_paper.json"
    )
    print(summary_line(results["igwo+lm"], floor[1]))


if __name__ == "__main__":
    main()
