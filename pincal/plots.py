"""Plots (matplotlib, PNG): per-pose errors before and after, histograms, convergence, method bars.

Every axis says its unit; every figure whose data are simulated says so in its title.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .identification.result import IdentificationResult  # noqa: E402
from .measurements import MeasurementSet  # noqa: E402
from .metrics import per_pose_errors, pose_errors  # noqa: E402
from .poe import PoeModel  # noqa: E402

NOMINAL_COLOUR = "#d95f02"
CALIBRATED_COLOUR = "#1b9e77"


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write a figure as PNG whole or not at all (temporary file, then rename)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _label(mset: MeasurementSet, name: str) -> str:
    return f"{name} set, {len(mset)} rows" + (" (SIMULATED data)" if mset.is_simulated else "")


def _errors(poe: PoeModel, mset: MeasurementSet) -> tuple[np.ndarray, np.ndarray | None]:
    return per_pose_errors(*pose_errors(poe, mset))


def plot_pose_errors(result: IdentificationResult, path: str | Path, which: str = "validation") -> Path:
    """Per-pose position [mm] and attitude [deg] errors before and after calibration (paper Figs. 4-5)."""
    mset = result.validation if which == "validation" and result.validation is not None else result.identification
    name = which if mset is result.validation else "identification"
    before = _errors(result.nominal, mset)
    after = _errors(result.model, mset)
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
    before, after = _errors(result.nominal, mset), _errors(result.model, mset)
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
