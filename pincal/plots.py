"""Plots (matplotlib, PNG): per-pose errors before and after, histograms, convergence, method bars.

Every axis says its unit; every figure whose data are simulated says so in its title.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from .files import replaced_on_success  # noqa: E402
from .identification.result import IdentificationResult  # noqa: E402
from .measurements import MeasurementSet  # noqa: E402
from .metrics import per_pose_errors  # noqa: E402

NOMINAL_COLOUR = "#d95f02"
CALIBRATED_COLOUR = "#1b9e77"


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write a figure as PNG whole or not at all (temporary file, then rename), and close it."""
    path = Path(path)
    # savefig takes the format from the temporary name's suffix
    with replaced_on_success(path, prefix="tmp", suffix=".png") as tmp:
        try:
            fig.savefig(tmp, dpi=110, bbox_inches="tight")
        finally:
            plt.close(fig)
    return path


def _label(mset: MeasurementSet, name: str) -> str:
    return f"{name} set, {len(mset)} rows" + (" (SIMULATED data)" if mset.is_simulated else "")


def _before_after(result: IdentificationResult, mset: MeasurementSet) -> tuple[tuple, tuple]:
    """Per-row errors of the nominal and the calibrated model, as the report counts them.

    Both are evaluated by the result's calibration problem on these rows: the nominal model with
    the target points and tracker registration fitted to it, the calibrated one with their
    joint estimates.
    """
    problem = result.problem.with_measurements(mset)
    nominal = result.nominal_parameters if result.nominal_parameters is not None else problem.zero()
    before = per_pose_errors(*problem.errors(nominal))
    after = per_pose_errors(*problem.errors(result.full_parameters))
    return before, after


def plot_pose_errors(result: IdentificationResult, path: str | Path, which: str = "validation") -> Path:
    """Per-pose position [mm] and attitude [deg] errors before and after calibration (paper Figs. 4-5)."""
    mset = result.validation if which == "validation" and result.validation is not None else result.identification
    name = which if mset is result.validation else "identification"
    before, after = _before_after(result, mset)
    rows = 2 if before[1] is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(9, 3.2 * rows), squeeze=False)
    index = np.arange(1, len(mset) + 1)
    panels = [("position error [mm]", 0), ("attitude error [deg]", 1)][:rows]
    for ax, (ylabel, k) in zip(axes[:, 0], panels, strict=True):
        ax.plot(index, before[k], "o-", ms=3, lw=0.8, color=NOMINAL_COLOUR, label="nominal model")
        ax.plot(index, after[k], "s-", ms=3, lw=0.8, color=CALIBRATED_COLOUR, label=f"calibrated ({result.method})")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("pose")
    axes[0, 0].set_title(f"Errors per pose, {_label(mset, name)}")
    return save_figure(fig, path)


def plot_error_histograms(result: IdentificationResult, path: str | Path, which: str = "validation") -> Path:
    """Histograms of position [mm] and attitude [deg] errors before and after calibration."""
    mset = result.validation if which == "validation" and result.validation is not None else result.identification
    name = which if mset is result.validation else "identification"
    before, after = _before_after(result, mset)
    cols = 2 if before[1] is not None else 1
    fig, axes = plt.subplots(1, cols, figsize=(5 * cols, 3.4), squeeze=False)
    for k, (ax, unit) in enumerate(zip(axes[0], ["position error [mm]", "attitude error [deg]"][:cols], strict=True)):
        b, a = before[k], after[k]
        assert b is not None and a is not None
        bins = np.linspace(0, max(b.max(), a.max()) * 1.02, 30)
        ax.hist(b, bins=bins, color=NOMINAL_COLOUR, alpha=0.6, label="nominal")
        ax.hist(a, bins=bins, color=CALIBRATED_COLOUR, alpha=0.8, label="calibrated")
        ax.set_xlabel(unit)
        ax.set_ylabel("poses")
        ax.legend(fontsize=8)
    fig.suptitle(f"Error histograms, {_label(mset, name)}", fontsize=10)
    return save_figure(fig, path)


def plot_convergence(
    histories: Mapping[str, Sequence[float] | np.ndarray],
    path: str | Path,
    title: str = "Convergence of the global stage",
    ylabel: str = "best fitness, eq. 13 [mm-equivalent]",
) -> Path:
    """Best fitness per iteration of one or more runs (e.g. GWO against IGWO)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, h in histories.items():
        ax.plot(np.arange(len(h)), h, label=name)
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    return save_figure(fig, path)


def plot_method_bars(
    values: Mapping[str, tuple[float, float | None]],
    path: str | Path,
    title: str,
    reference: Mapping[str, tuple[float, float | None]] | None = None,
    reference_label: str = "paper",
) -> Path:
    """Bars of ACPE [mm] and ACAE [deg] per method, optionally beside reference values."""
    names = list(values)
    x = np.arange(len(names))
    width = 0.38 if reference else 0.7
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for k, (ax, unit) in enumerate(zip(axes, ["ACPE [mm]", "ACAE [deg]"], strict=True)):
        ours = [np.nan if values[n][k] is None else values[n][k] for n in names]
        ax.bar(x - (width / 2 if reference else 0), ours, width, color=CALIBRATED_COLOUR, label="pincal")
        if reference:
            ref = [np.nan if reference.get(n, (None, None))[k] is None else reference[n][k] for n in names]
            ax.bar(x + width / 2, ref, width, color=NOMINAL_COLOUR, alpha=0.7, label=reference_label)
        ax.set_xticks(x, names, rotation=20, fontsize=8)
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)


def plot_stage_convergence(result: IdentificationResult, path: str | Path) -> Path:
    """Convergence of a calibration: the global stage's best fitness, and each LM run's cost.

    Left panel (when the method has a global stage): best eq. 13 fitness per iteration of the
    grey-wolf pack. Right panel: least-squares cost per accepted Levenberg-Marquardt step
    (the LM probe and the refinement). Both are sums over the identification rows, in the
    units of :attr:`IdentificationResult.weighting` (stated on the axes).
    """
    global_stages = [s for s in result.stages if s.history_kind == "fitness"]
    lm_stages = [s for s in result.stages if s.history_kind == "cost"]
    panels = [p for p in (global_stages, lm_stages) if p]
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 3.8), squeeze=False)
    weighted = result.weighting.sigma_position_m is None
    for ax, stages in zip(axes[0], panels, strict=True):
        is_global = stages[0].history_kind == "fitness"
        for s in stages:
            h = np.asarray(s.history, dtype=float)
            ax.plot(np.arange(len(h)), h, "-" if is_global else "o-", ms=3, label=f"{s.name} ({s.note})")
        ax.set_xlabel("iteration" if is_global else "accepted LM step")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if is_global:
            ax.set_ylabel("best fitness, eq. 13 [mm-equivalent]" if weighted else "best fitness, eq. 13 [-]")
            ax.set_title("global stage: best wolf per iteration", fontsize=9)
        else:
            ax.set_ylabel("least-squares cost [mm^2-equivalent]" if weighted else "least-squares cost [-]")
            ax.set_title("Levenberg-Marquardt", fontsize=9)
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    simulated = " (SIMULATED data)" if result.identification.is_simulated else ""
    fig.suptitle(
        f"Convergence of {result.method}, {len(result.identification)} identification rows{simulated}", fontsize=10
    )
    return save_figure(fig, path)


def write_result_plots(result: IdentificationResult, folder: str | Path) -> list[Path]:
    """Write every plot of a calibration into ``folder``; returns the files written.

    ``pose_errors_identification.png`` and ``pose_errors_validation.png`` (per-pose position
    and attitude errors before and after, the paper's Figs. 4-5), ``histograms_identification.png``
    and ``histograms_validation.png``, and ``convergence.png``. The validation files are written
    only when the result has a validation set.
    """
    folder = Path(folder)
    sets = ["identification"] + (["validation"] if result.validation is not None else [])
    written = []
    for which in sets:
        written.append(plot_pose_errors(result, folder / f"pose_errors_{which}.png", which=which))
        written.append(plot_error_histograms(result, folder / f"histograms_{which}.png", which=which))
    written.append(plot_stage_convergence(result, folder / "convergence.png"))
    return written
