"""The default against every fixed choice on realistic SIMULATED campaigns (pincal.identification.campaigns).

For each stress case (few poses, one or three reflectors, mocap-level noise, unmodelled
compliance, poses in part of the workspace, validation on another day) and seed, the RMS
position error [mm] on 200 validation configurations over the whole workspace of:

- the registered nominal model (nominal kinematics, tracker frame and reflector points fitted);
- pincal's default (``error_model="auto"``, ``prior="auto"``: chosen by cross-validation);
- every fixed choice of {poe42, revolute} x {plain, each prior of the default's list}, the best
  of which ("best in hindsight") no user could pick without the validation data.

The columns "vs nominal" and "vs best" are the default's ratios; the design goal: never above
1.00 against the nominal model, at most 1.10 against the best in hindsight.

The last line is the summary the README shows (the worst ratios, and on how many runs the default
is within 10 % of the best in hindsight); ``--summary`` prints only it (the same runs).

Usage: python scripts/benchmark_stress.py [--seeds 2] [--cases 0,3,9] [--summary]
"""

from __future__ import annotations

import argparse
import os
import time

from pincal.identification import calibrate
from pincal.identification.campaigns import STRESS_CASES, fixed_choice_errors, make_campaign, validation_rms_mm
from pincal.kinematics.tables import format_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2, help="seeds per case (default: 2)")
    parser.add_argument("--cases", default=None, help="case indices, comma separated (default: all)")
    parser.add_argument("--summary", action="store_true", help="only the summary line (the README's)")
    args = parser.parse_args()
    indices = range(len(STRESS_CASES)) if args.cases is None else [int(k) for k in args.cases.split(",")]
    rows, worst_nominal, worst_best, within = [], 0.0, 0.0, 0
    for index in indices:
        case = STRESS_CASES[index]
        for seed in range(args.seeds):
            c = make_campaign(case, seed)
            t = time.perf_counter()
            default = calibrate(c.nominal, c.identification, method="lm", frame=case.frame)
            elapsed = time.perf_counter() - t
            other_day = case.other_day
            nominal = validation_rms_mm(default, c.validation, other_day, nominal=True)
            auto = validation_rms_mm(default, c.validation, other_day)
            fixed = fixed_choice_errors(c)
            best_name = min(fixed, key=fixed.get)
            worst_nominal = max(worst_nominal, auto / nominal)
            worst_best = max(worst_best, auto / fixed[best_name])
            within += auto <= 1.10 * fixed[best_name]
            rows.append(
                [
                    f"{index}: {case.name}",
                    seed,
                    f"{nominal:.3f}",
                    f"{auto:.3f}",
                    default.selection.chosen.name if default.selection else "-",
                    f"{fixed['poe42']:.3f}",
                    f"{fixed[best_name]:.3f} ({best_name})",
                    f"{auto / nominal:.2f}",
                    f"{auto / fixed[best_name]:.2f}",
                    f"{elapsed:.2f}",
                ]
            )
    headers = ["case", "seed", "nominal", "default", "default chose", "poe42 plain", "best in hindsight"]
    headers += ["vs nominal", "vs best", "time [s]"]
    if not args.summary:
        print(f"SIMULATED stress cases; {os.cpu_count()} cores; validation RMS position error [mm] over 200 poses")
        print(format_table(headers, rows))
    print(
        f"stress cases (scripts/benchmark_stress.py; SIMULATED, {len(indices)} cases x {args.seeds} seeds): "
        f"pincal's default at most {worst_nominal:.2f}x the registered nominal model's validation RMS, within 10 % "
        f"of the best fixed choice in hindsight on {within} of {len(rows)} (worst {worst_best:.2f}x)"
    )


if __name__ == "__main__":
    main()
