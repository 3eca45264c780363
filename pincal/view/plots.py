"""Plots (matplotlib, PNG): per-pose errors before and after, histograms, workspace, convergence, method bars.

Every axis says its unit in words; errors are on log axes, where a calibrated model 40 times
better than the nominal one still reads; legends sit outside the data; every figure whose data
are simulated says so in its title.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from pincal.files import replaced_on_success  # noqa: E402
from pincal.identification.metrics import per_pose_errors  # noqa: E402
from pincal.identification.result import IdentificationResult, StageResult  # noqa: E402
from pincal.measurements.sets import MeasurementSet  # noqa: E402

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
    problem = result.problem.held_out(mset)
    nominal = result.nominal_parameters if result.nominal_parameters is not None else result.problem.zero()
    before = per_pose_errors(*problem.errors(nominal))
    after = per_pose_errors(*problem.errors(result.full_parameters))
    return before, after


def _chosen_set(result: IdentificationResult, which: str) -> tuple[MeasurementSet, str]:
    if which == "validation" and result.validation is not None:
        return result.validation, "validation"
    return result.identification, "identification"


#: Quantities per panel (as :func:`pincal.identification.metrics.per_pose_errors` returns them): axis label, unit.
_QUANTITIES = (("position error [mm]", "mm"), ("attitude error [deg]", "deg"))


def _positive(values: np.ndarray) -> np.ndarray:
    """Values for a log axis: zeros (an exact fit) drawn at a tenth of the smallest positive value."""
    values = np.asarray(values, dtype=float)
    positive = values[values > 0]
    floor = positive.min() / 10 if len(positive) else 1e-12
    return np.maximum(values, floor)


def _legend_below(fig: Figure, ax: Axes, ncol: int = 4) -> None:
    """One legend for the figure, below its axes (outside the data)."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)


def plot_pose_errors(result: IdentificationResult, path: str | Path, which: str = "validation") -> Path:
    """Per-pose position [mm] and attitude [deg] errors before and after calibration (paper Figs. 4-5).

    Log axes, so that the calibrated model's errors (often 40 times smaller) read as well as the
    nominal one's; a dashed line and its value mark each model's mean.
    """
    mset, name = _chosen_set(result, which)
    before, after = _before_after(result, mset)
    rows = 2 if before[1] is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(9, 2.9 * rows + 0.6), squeeze=False, layout="constrained")
    index = np.arange(1, len(mset) + 1)
    for k, ax in enumerate(axes[:, 0]):
        ylabel, unit = _QUANTITIES[k]
        for errors, colour, marker, label in (
            (before[k], NOMINAL_COLOUR, "o", "nominal model"),
            (after[k], CALIBRATED_COLOUR, "s", f"calibrated model ({result.method})"),
        ):
            values = np.asarray(errors, dtype=float)
            ax.plot(index, _positive(values), marker + "-", ms=2.5, lw=0.7, color=colour, label=label)
            mean = float(values.mean())
            ax.axhline(mean, color=colour, ls="--", lw=1.0)
            ax.annotate(
                f"mean {mean:.3g} {unit}",
                (1.0, mean),
                xycoords=("axes fraction", "data"),
                xytext=(4, 0),
                textcoords="offset points",
                va="center",
                fontsize=8,
                color=colour,
            )
        ax.set_yscale("log")
        ax.set_ylabel(ylabel + ", log scale")
        ax.set_xlim(0, len(mset) + 1)
        ax.grid(alpha=0.3, which="both")
    axes[-1, 0].set_xlabel("pose (row of the measurement file)")
    axes[0, 0].set_title(f"Errors per pose, {_label(mset, name)}", fontsize=10)
    _legend_below(fig, axes[0, 0])
    return save_figure(fig, path)


def plot_error_histograms(result: IdentificationResult, path: str | Path, which: str = "validation") -> Path:
    """Histograms of position [mm] and attitude [deg] errors, each model with its own bins, on a log axis.

    Each model's errors are binned between their own smallest and largest value (log-spaced
    bins), so the calibrated model's narrow distribution is resolved as finely as the nominal one.
    """
    mset, name = _chosen_set(result, which)
    before, after = _before_after(result, mset)
    cols = 2 if before[1] is not None else 1
    fig, axes = plt.subplots(1, cols, figsize=(5 * cols, 3.6), squeeze=False, layout="constrained")
    for k, ax in enumerate(axes[0]):
        xlabel, unit = _QUANTITIES[k]
        for errors, colour, label in (
            (before[k], NOMINAL_COLOUR, "nominal model"),
            (after[k], CALIBRATED_COLOUR, f"calibrated model ({result.method})"),
        ):
            raw = np.asarray(errors, dtype=float)
            values = _positive(raw)  # a log axis cannot show an exact zero
            bins = np.geomspace(values.min() / 1.05, values.max() * 1.05, 16)
            ax.hist(values, bins=bins, color=colour, alpha=0.65, label=label)
            mean = float(raw.mean())  # the data's mean, as the per-pose figure prints it
            ax.axvline(mean, color=colour, ls="--", lw=1.0)
            ax.annotate(
                f"mean\n{mean:.3g} {unit}",
                (mean, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(3, -3),
                textcoords="offset points",
                va="top",
                fontsize=7,
                color=colour,
            )
        ax.set_xscale("log")
        ax.set_xlabel(xlabel + ", log scale")
        ax.set_ylabel("poses")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle(f"Error histograms, {_label(mset, name)}", fontsize=10)
    _legend_below(fig, axes[0, 0])
    return save_figure(fig, path)


def plot_workspace_errors(result: IdentificationResult, path: str | Path) -> Path:
    """Position error [mm] of both models against the tool's distance [m] from the base frame {S}, every row.

    Identification rows are filled, validation rows open; the distance is that of the calibrated
    model's tool frame origin at the row's joint values.
    """
    sets = [("identification", result.identification)]
    if result.validation is not None:
        sets.append(("validation", result.validation))
    fig, ax = plt.subplots(figsize=(8, 4.2), layout="constrained")
    for name, mset in sets:
        distance = np.linalg.norm(result.model.forward(mset.joints)[:, :3, 3], axis=1)
        before, after = _before_after(result, mset)
        for errors, colour, model in (
            (before[0], NOMINAL_COLOUR, "nominal"),
            (after[0], CALIBRATED_COLOUR, "calibrated"),
        ):
            filled = name == "identification"
            ax.scatter(
                distance,
                _positive(np.asarray(errors, dtype=float)),
                s=14,
                marker="o" if model == "nominal" else "s",
                facecolors=colour if filled else "none",
                edgecolors=colour,
                linewidths=0.8,
                label=f"{model} model, {name} rows",
            )
    ax.set_yscale("log")
    ax.set_xlabel("distance of the tool from the base frame {S} [m]")
    ax.set_ylabel("position error [mm], log scale")
    ax.grid(alpha=0.3, which="both")
    simulated = " (SIMULATED data)" if result.identification.is_simulated else ""
    ax.set_title(f"Position error across the workspace, {result.method}{simulated}", fontsize=10)
    _legend_below(fig, ax, ncol=2)
    return save_figure(fig, path)


def _cost_units(result: IdentificationResult, squared: bool) -> str:
    """The unit of eq. 13's fitness (or of the LM cost, ``squared``) in words."""
    weighting = result.weighting
    if weighting.sigma_position_m is not None:
        return "no unit: each residual divided by its standard deviation"
    rad_mm = math.sqrt(weighting.k1_mm2_per_rad2)
    return f"{'mm²' if squared else 'mm'}, with 1 rad of attitude error counted as {rad_mm:g} mm"


def plot_convergence(
    histories: Mapping[str, Sequence[float] | np.ndarray],
    path: str | Path,
    title: str = "Convergence of the global stage",
    ylabel: str = "best eq. 13 fitness [mm, 1 rad counted as 10 mm]",
) -> Path:
    """Best fitness per iteration of one or more runs (e.g. GWO against IGWO), log axis."""
    fig, ax = plt.subplots(figsize=(7, 4.4), layout="constrained")
    for name, h in histories.items():
        ax.plot(np.arange(len(h)), h, label=name)
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.set_title(title, fontsize=10)
    _legend_below(fig, ax, ncol=2)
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
    """Convergence of a calibration: each LM run's cost per step, and what the global stage gained.

    Right (or only) panel: least-squares cost per accepted Levenberg-Marquardt step on a log
    axis, for the LM probe and the refinement, start and end values written. Left panel (when
    the method has a global stage): the best eq. 13 fitness of the grey-wolf pack relative to
    its start [%] per iteration, or, when it never improved on its start (a pack seeded with
    the LM probe's estimate often does not), a note saying so with the fitness it kept. Units
    follow :attr:`IdentificationResult.weighting` and are stated in words.
    """
    global_stages = [s for s in result.stages if s.history_kind == "fitness"]
    lm_stages = [s for s in result.stages if s.history_kind == "cost"]
    panels = [p for p in (global_stages, lm_stages) if p]
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4.0), squeeze=False, layout="constrained")
    for ax, stages in zip(axes[0], panels, strict=True):
        if stages[0].history_kind == "fitness":
            seeded = any(s.name == "lm-probe" for s in result.stages)
            _global_panel(ax, stages, _cost_units(result, squared=False), seeded)
        else:
            _lm_panel(ax, stages, _cost_units(result, squared=True))
    simulated = " (SIMULATED data)" if result.identification.is_simulated else ""
    fig.suptitle(
        f"Convergence of {result.method}, {len(result.identification)} identification rows{simulated}", fontsize=10
    )
    return save_figure(fig, path)


def _global_panel(ax: Axes, stages: Sequence[StageResult], units: str, seeded: bool) -> None:
    """The global stages' improvement of the best fitness over their start [%], or a note that there was none."""
    ax.set_title(f"global stage: best wolf against its start\n(fitness in {units})", fontsize=9)
    improved = False
    for s in stages:
        h = np.asarray(s.history, dtype=float)
        gain = 100.0 * (h[0] - h) / h[0] if h[0] > 0 else np.zeros_like(h)
        if gain.max() > 1e-9:
            improved = True
            ax.plot(np.arange(len(h)), gain, "-", label=f"{s.name}: {h[0]:.4g} -> {h[-1]:.4g} ({s.note})")
    if improved:
        ax.set_xlabel("iteration")
        ax.set_ylabel("improvement of the best eq. 13 fitness\nover the stage's start [%]")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
        return
    ax.set_axis_off()
    lines = [
        f"{s.name} found no improvement over its start\n"
        f"(best eq. 13 fitness {s.history[0]:.4g} throughout {len(s.history) - 1} iterations; {s.note})"
        for s in stages
    ]
    if seeded:
        lines.append("its pack starts from the LM probe's estimate, which it could not better")
    ax.text(0.5, 0.5, "\n\n".join(lines), ha="center", va="center", fontsize=8, wrap=True, transform=ax.transAxes)


def _lm_panel(ax: Axes, stages: Sequence[StageResult], units: str) -> None:
    """Least-squares cost per accepted LM step, log axis, each run's start and end values in its label."""
    for s in stages:
        h = np.asarray(s.history, dtype=float)
        ax.plot(np.arange(len(h)), h, "o-", ms=3, label=f"{s.name}: {h[0]:.3g} -> {h[-1]:.3g} ({s.note})")
    ax.set_xlabel("accepted Levenberg-Marquardt step")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("sum of squared residuals, log scale")
    ax.set_title(f"Levenberg-Marquardt\n(cost in {units})", fontsize=9)
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper right")


def write_result_plots(result: IdentificationResult, folder: str | Path) -> list[Path]:
    """Write every plot of a calibration into ``folder``; returns the files written.

    ``pose_errors_identification.png`` and ``pose_errors_validation.png`` (per-pose position
    and attitude errors before and after, the paper's Figs. 4-5), ``histograms_identification.png``
    and ``histograms_validation.png``, ``workspace_errors.png`` (error against the tool's
    distance from the base) and ``convergence.png``. The validation files are written only when
    the result has a validation set. For rows of fixed features (a sensor's targets),
    ``feature_spread.png`` too (:mod:`pincal.view.kind_plots`).
    """
    folder = Path(folder)
    sets = ["identification"] + (["validation"] if result.validation is not None else [])
    written = []
    for which in sets:
        written.append(plot_pose_errors(result, folder / f"pose_errors_{which}.png", which=which))
        written.append(plot_error_histograms(result, folder / f"histograms_{which}.png", which=which))
    written.append(plot_workspace_errors(result, folder / "workspace_errors.png"))
    written.append(plot_stage_convergence(result, folder / "convergence.png"))
    from pincal.view.kind_plots import write_kind_plots  # the fixed features of a kind that has them

    return written + write_kind_plots(result, folder)
