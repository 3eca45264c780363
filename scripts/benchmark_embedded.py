"""The embedded SIMULATED TX60 campaign on all its rows: the nominal model's errors and the truth's (the noise floor).

Reads ``pincal/measurements/data/tx60_table2_simulated.csv`` (``load_default``) and its truth
(``default_campaign().truth``: the nominal TX60 plus the paper's Table 2 errors), and prints the
mean and largest position [mm] and orientation [deg] error of each model against the file's
rows, with the mean norm a 3-D Gaussian of the stated noise has (sigma 2 sqrt(2/pi) per axis
sigma), which the truth's row should show.

Usage: python scripts/benchmark_embedded.py
"""

from __future__ import annotations

import math

from pincal.identification.metrics import evaluate
from pincal.kinematics.tables import format_table
from pincal.measurements.datasets import DEFAULT_DATA_FILE, DEFAULT_NOISE, default_campaign, load_default


def main() -> None:
    nominal, data = load_default()
    truth = default_campaign(nominal).truth
    rows = []
    for name, model in (("nominal TX60", nominal), ("the truth (the noise floor)", truth)):
        s = evaluate(model, data)
        rows.append([name, f"{s.acpe_mm:.4f}", f"{s.max_mm:.4f}", f"{s.acae_deg:.4f}", f"{s.max_deg:.4f}"])
    print(
        format_table(
            ["model", "ACPE [mm]", "max [mm]", "ACAE [deg]", "max [deg]"],
            rows,
            title=f"the embedded campaign {DEFAULT_DATA_FILE} (SIMULATED), all {len(data)} rows",
        )
    )
    sigma_mm = DEFAULT_NOISE.sigma_position_m * 1e3
    expected = sigma_mm * 2 * math.sqrt(2 / math.pi)
    print(f"mean norm of a 3-D Gaussian of {sigma_mm:g} mm per axis: {expected:.4f} mm")


if __name__ == "__main__":
    main()
