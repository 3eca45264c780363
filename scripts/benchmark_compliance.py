"""Joint compliance on SIMULATED campaigns: what the block buys under gravity deflections, and what it costs.

Per robot (TX60 with the paper's Table 2 errors, UR10 with random 1 mm / 1 mrad errors) and seed:
160 random poses (110 identify, 50 validate), full pose, noise 0.010 mm and 0.003 deg per axis.
The compliant truth adds deflections of joints 2 and 3 proportional to their gravity torque
(the URDF's inertias), scaled to 0.5 mm RMS at the tool. Figures: mean validation position error
[mm] of plain LM (poe42, no prior) and of LM with the compliance block (``ComplianceSettings()``), on the
rigid truth (the noise floor) and on the compliant one; time of the whole ``calibrate`` call with
the block relative to without, in the same process.

Usage: python scripts/benchmark_compliance.py [--seeds 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pincal import PoeModel, load_robot
from pincal.identification import CalibrationSettings, calibrate
from pincal.kinematics.compliance import ComplianceSettings, torque_compliance, with_compliance
from pincal.kinematics.robots import default_frames
from pincal.kinematics.tables import format_table
from pincal.measurements.simulation import random_truth, simulate_campaign, table2_truth


def compliant(nominal: PoeModel, truth: PoeModel, tool_rms_m: float = 0.5e-3) -> tuple[PoeModel, np.ndarray]:
    """The truth with joints 2 and 3 compliant, deflecting the tool by ``tool_rms_m`` RMS over random poses."""
    Q = nominal.random_configurations(200, 0)
    c = np.zeros(nominal.n_joints)
    c[1] = c[2] = 1e-7
    moved = with_compliance(truth, torque_compliance(nominal, c)).forward(Q)[:, :3, 3] - truth.forward(Q)[:, :3, 3]
    c *= tool_rms_m / np.sqrt(np.mean(np.sum(moved**2, axis=1)))
    return with_compliance(truth, torque_compliance(nominal, c)), c


def main() -> None:
    """Print one row per robot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="campaigns per robot (default: 5)")
    args = parser.parse_args()
    settings = CalibrationSettings(uncertainty_samples=0)
    rows = []
    for robot in ("tx60", "ur10"):
        frames = default_frames(robot)
        assert frames is not None
        nominal = PoeModel.from_pinocchio(load_robot(robot), frames.tool, frames.base)
        rigid = table2_truth(nominal) if robot == "tx60" else random_truth(nominal, 1)[0]
        soft, c = compliant(nominal, rigid)
        errors: dict[tuple[str, str], list[float]] = {}
        times: dict[str, float] = {"plain": 0.0, "block": 0.0}
        for seed in range(3, 3 + args.seeds):
            for truth_name, truth in (("rigid", rigid), ("soft", soft)):
                ident, valid = simulate_campaign(nominal, truth, 160, seed=seed).measurements.split(110, seed=0)
                for name, compliance in (("plain", None), ("block", ComplianceSettings())):
                    t0 = time.perf_counter()
                    result = calibrate(
                        nominal, ident, "lm", "poe42", validation=valid, prior=None, settings=settings,
                        compliance=compliance,
                    )  # fmt: skip
                    times[name] += time.perf_counter() - t0
                    assert result.validation_after is not None
                    errors.setdefault((truth_name, name), []).append(result.validation_after.acpe_mm)
        mean = {key: float(np.mean(v)) for key, v in errors.items()}
        floor = mean[("rigid", "plain")]
        rows.append(
            [
                robot,
                f"{c[1]:.2e}, {c[2]:.2e}",
                f"{floor:.4f}",
                f"{mean[('rigid', 'block')]:.4f} ({100 * (mean[('rigid', 'block')] / floor - 1):+.1f} %)",
                f"{mean[('soft', 'plain')]:.4f} ({mean[('soft', 'plain')] / floor:.1f}x)",
                f"{mean[('soft', 'block')]:.4f} ({mean[('soft', 'block')] / floor:.2f}x)",
                f"{times['block'] / times['plain']:.2f}",
            ]
        )
    headers = ["robot", "c2, c3 [rad/(N m)]", "rigid, plain", "rigid, block", "soft, plain", "soft, block"]
    headers.append("time block/plain")
    title = f"SIMULATED: mean validation ACPE [mm] over {args.seeds} campaigns, LM poe42 (0.5 mm RMS gravity sag)"
    print(format_table(headers, rows, title))


if __name__ == "__main__":
    main()
