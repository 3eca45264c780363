"""Plots (matplotlib, PNG): per-pose errors before and after, histograms, workspace, convergence, method bars.

Every axis says its unit in words; errors are on log axes, where a calibrated model 40 times
better than the nominal one still reads; legends sit outside the data; every figure whose data
are simulated says so in its title.

The figures lay themselves out without measuring their text (:mod:`pincal.view.figures`: a
fixed grid of axes with margins in inches, plain tick labels, no layout engine), so drawing one
is a single pass of the Agg renderer.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.ticker import MaxNLocator

from pincal.identification.metrics import per_pose_errors
from pincal.identification.result import IdentificationResult, StageResult
from pincal.measurements.sets import MeasurementSet
from pincal.view.figures import (
    FixedLayout,
    LegendEntry,
    axes_title,
    legend_below,
    linear_ticks,
    log_ticks,
    place_labels,
    save_figure,
    value_scale,
)
from pincal.view.processes import Job, draw_in_processes, one_figure

NOMINAL_COLOUR = "#d95f02"
CALIBRATED_COLOUR = "#1b9e77"

#: Per-row errors of one set, as :func:`pincal.identification.metrics.per_pose_errors` returns them:
#: ``(position [mm], attitude [deg] or None)``.
Errors = tuple


# ---------------------------------------------------------------------- what the figures show
def _label(mset: MeasurementSet, name: str) -> str:
    return f"{name} set, {len(mset)} rows" + (" (SIMULATED data)" if mset.is_simulated else "")


def _calibrated_label(result: IdentificationResult) -> str:
    """``calibrated model (igwo+lm)``, naming the stage whose estimate is the result when it is not the method."""
    if result.chosen == result.method:
        return f"calibrated model ({result.method})"
    if result.chosen == "nominal":
        return f"calibrated model ({result.method}: the nominal model kept)"
    return f"calibrated model ({result.method}: its {result.chosen} estimate)"


def _before_after(result: IdentificationResult, mset: MeasurementSet) -> tuple[Errors, Errors]:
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


# ---------------------------------------------------------------------- per-pose errors
def plot_pose_errors(result: IdentificationResult, path: str | Path, which: str = "validation") -> Path:
    """Per-pose position [mm] and attitude [deg] errors before and after calibration (paper Figs. 4-5).

    Log axes, so that the calibrated model's errors (often 40 times smaller) read as well as the
    nominal one's; a dashed line and its value mark each model's mean. The x axis counts the
    rows of the set (identification or validation) in their file order, 1 first.
    """
    mset, name = _chosen_set(result, which)
    return _pose_errors_figure(result, mset, name, _before_after(result, mset), path)


def _pose_errors_figure(
    result: IdentificationResult, mset: MeasurementSet, name: str, errors: tuple[Errors, Errors], path: str | Path
) -> Path:
    before, after = errors
    rows = 2 if before[1] is not None else 1
    layout = FixedLayout(9.0, 2.6 * rows + 1.35, rows=rows, left=0.95, right=1.35, top=0.4, bottom=0.95, hgap=0.3)
    fig, axes = layout.figure()
    n_items = len(before[0])  # a row, or a ball-bar pair's two rows
    index = np.arange(1, n_items + 1)
    for k, ax in enumerate(axes[:, 0]):
        ylabel, unit = _QUANTITIES[k]
        shown = []
        for values, (label, style) in zip((before[k], after[k]), _pose_styles(result), strict=True):
            values = np.asarray(values, dtype=float)
            shown.append(_positive(values))
            colour = style["color"]
            ax.plot(index, shown[-1], label=label, **style)
            mean = float(values.mean())
            ax.axhline(mean, color=colour, ls="--", lw=1.0)
            ax.text(1.006, mean, f"mean {mean:.3g} {unit}", transform=ax.get_yaxis_transform(), va="center",
                    fontsize=8, color=colour)  # fmt: skip
        log_ticks(ax, "y", np.concatenate(shown))
        ax.set_ylabel(ylabel + ", log scale")
        ax.set_xlim(0, n_items + 1)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, nbins=6))
        ax.grid(alpha=0.3, axis="y")
        place_labels(fig, ax)
        if k < rows - 1:
            ax.tick_params(labelbottom=False)
    what = "row" if n_items == len(mset) else "item (a row, or a ball-bar pair)"
    axes[-1, 0].set_xlabel(f"{what} of the {name} set (1 to {n_items}, in file order)")
    axes_title(axes[0, 0], f"Errors per pose, {_label(mset, name)}", fontsize=10)
    legend_below(fig, _pose_styles(result))
    return save_figure(fig, path)


def _pose_styles(result: IdentificationResult) -> list[LegendEntry]:
    """Label and line style of each model in the per-pose figure (and its legend)."""
    return [
        ("nominal model", {"color": NOMINAL_COLOUR, "marker": "o", "ms": 2.5, "lw": 0.7}),
        (_calibrated_label(result), {"color": CALIBRATED_COLOUR, "marker": "s", "ms": 2.5, "lw": 0.7}),
    ]


# ---------------------------------------------------------------------- histograms
def plot_error_histograms(result: IdentificationResult, path: str | Path, which: str = "validation") -> Path:
    """Histograms of position [mm] and attitude [deg] errors, each model with its own bins, on a log axis.

    Each model's errors are binned between their own smallest and largest value (log-spaced
    bins), so the calibrated model's narrow distribution is resolved as finely as the nominal
    one. A dashed line marks each model's mean; the panel's title gives both means.
    """
    mset, name = _chosen_set(result, which)
    return _histograms_figure(result, mset, name, _before_after(result, mset), path)


def _histograms_figure(
    result: IdentificationResult, mset: MeasurementSet, name: str, errors: tuple[Errors, Errors], path: str | Path
) -> Path:
    before, after = errors
    cols = 2 if before[1] is not None else 1
    layout = FixedLayout(5.0 * cols, 3.9, cols=cols, left=0.75, right=0.2, top=0.75, bottom=0.95, wgap=0.8)
    fig, axes = layout.figure()
    for k, ax in enumerate(axes[0]):
        xlabel, unit = _QUANTITIES[k]
        means, shown = [], []
        for values, colour, label in (
            (before[k], NOMINAL_COLOUR, "nominal model"),
            (after[k], CALIBRATED_COLOUR, _calibrated_label(result)),
        ):
            raw = np.asarray(values, dtype=float)
            positive = _positive(raw)  # a log axis cannot show an exact zero
            bins = np.geomspace(positive.min() / 1.05, positive.max() * 1.05, 16)
            shown.append(bins)
            counts, _ = np.histogram(positive, bins=bins)
            ax.stairs(counts, bins, fill=True, color=colour, alpha=0.65, label=label)  # one patch, not 15 bars
            mean = float(raw.mean())  # the data's mean, as the per-pose figure prints it
            ax.axvline(mean, color=colour, ls="--", lw=1.0)
            means.append(f"{mean:.3g} {unit}")
        log_ticks(ax, "x", np.concatenate(shown), max_labels=6)
        ax.set_xlabel(xlabel + ", log scale")
        ax.set_ylabel("poses")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        place_labels(fig, ax, y_left=0.45)
        axes_title(ax, f"means (dashed): nominal {means[0]}, calibrated {means[1]}")
    fig.suptitle(f"Error histograms, {_label(mset, name)}", fontsize=10, y=1 - 0.12 / layout.height, va="top")
    swatch = {"lw": 6, "alpha": 0.65, "solid_capstyle": "butt"}
    legend_below(
        fig,
        [
            ("nominal model", {"color": NOMINAL_COLOUR, **swatch}),
            (_calibrated_label(result), {"color": CALIBRATED_COLOUR, **swatch}),
        ],
    )
    return save_figure(fig, path)


# ---------------------------------------------------------------------- workspace
def plot_workspace_errors(result: IdentificationResult, path: str | Path) -> Path:
    """Position error [mm] of both models against the tool's distance [m] from the base frame {S}, every row.

    Identification rows are filled, validation rows open; the distance is that of the calibrated
    model's tool frame origin at the row's joint values.
    """
    sets = [("identification", result.identification)]
    if result.validation is not None:
        sets.append(("validation", result.validation))
    return _workspace_figure(result, [(name, mset, _before_after(result, mset)) for name, mset in sets], path)


def _workspace_figure(
    result: IdentificationResult, sets: Sequence[tuple[str, MeasurementSet, tuple[Errors, Errors]]], path: str | Path
) -> Path:
    fig, axes = FixedLayout(8.0, 4.6, left=0.95, right=0.25, top=0.4, bottom=1.15).figure()
    ax = axes[0, 0]
    shown, entries = [], []
    for name, mset, (before, after) in sets:
        distance = np.linalg.norm(result.model.forward(mset.joints)[:, :3, 3], axis=1)
        items = result.problem.held_out(mset).target.kind.layout.item_rows[:, 0]  # a pair: at its first row
        distance = distance[items]
        for errors, colour, model in (
            (before[0], NOMINAL_COLOUR, "nominal"),
            (after[0], CALIBRATED_COLOUR, "calibrated"),
        ):
            filled = name == "identification"
            shown.append(_positive(np.asarray(errors, dtype=float)))
            ax.scatter(
                distance,
                shown[-1],
                s=14,
                marker="o" if model == "nominal" else "s",
                facecolors=colour if filled else "none",
                edgecolors=colour,
                linewidths=0.8,
                label=f"{model} model, {name} rows",
            )
            face = colour if filled else "none"
            marker = {"marker": "o" if model == "nominal" else "s", "ms": 4, "mfc": face, "mec": colour, "mew": 0.8}
            entries.append((f"{model} model, {name} rows", {"ls": "none", "color": colour, **marker}))
    log_ticks(ax, "y", np.concatenate(shown))
    ax.set_xlabel("distance of the tool from the base frame {S} [m]")
    ax.set_ylabel("position error [mm], log scale")
    ax.grid(alpha=0.3)
    place_labels(fig, ax)
    simulated = " (SIMULATED data)" if result.identification.is_simulated else ""
    axes_title(ax, f"Position error across the workspace, {result.method}{simulated}", fontsize=10)
    legend_below(fig, sorted(entries, key=lambda e: "calibrated" in e[0]), ncol=2)
    return save_figure(fig, path)


# ---------------------------------------------------------------------- convergence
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
    ylabel: str = "best eq. 13 fitness [mm; 1 rad as 10 mm]",
) -> Path:
    """Best fitness per iteration of one or more runs (e.g. GWO against IGWO); a log axis where they span a decade."""
    fig, axes = FixedLayout(7.0, 4.8, left=0.9, top=0.45, bottom=1.0).figure()
    ax = axes[0, 0]
    entries: list[LegendEntry] = []
    for name, h in histories.items():
        (line,) = ax.plot(np.arange(len(h)), h, label=name)
        entries.append((name, {"color": line.get_color(), "lw": 1.5}))
    ax.set_xlabel("iteration")
    log = value_scale(ax, np.concatenate([np.asarray(h, dtype=float) for h in histories.values()]))
    ax.set_ylabel(ylabel + (", log scale" if log else ""))
    ax.grid(alpha=0.3)
    place_labels(fig, ax, y_left=0.6)
    axes_title(ax, title, fontsize=10)
    legend_below(fig, entries, ncol=2)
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
    fig, axes = FixedLayout(11.0, 4.0, cols=2, left=0.8, top=0.5, bottom=0.9, wgap=0.9).figure()
    for k, (ax, unit) in enumerate(zip(axes[0], ["ACPE [mm]", "ACAE [deg]"], strict=True)):
        ours = [np.nan if values[n][k] is None else values[n][k] for n in names]
        ax.bar(x - (width / 2 if reference else 0), ours, width, color=CALIBRATED_COLOUR, label="pincal")
        if reference:
            ref = [np.nan if reference.get(n, (None, None))[k] is None else reference[n][k] for n in names]
            ax.bar(x + width / 2, ref, width, color=NOMINAL_COLOUR, alpha=0.7, label=reference_label)
        ax.set_xticks(x, names, rotation=20, fontsize=8)
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8)
        place_labels(fig, ax, y_left=0.5)
    fig.suptitle(title, fontsize=10, y=1 - 0.12 / 4.0, va="top")
    return save_figure(fig, path)


def plot_stage_convergence(result: IdentificationResult, path: str | Path) -> Path:
    """Convergence of a calibration: each LM run's cost per step, and what the global stage gained.

    Right (or only) panel: least-squares cost per accepted Levenberg-Marquardt step, for the LM
    probe and the refinement, start and end values written; on a log axis when the costs span
    more than a factor of 10, else on a linear one (a log axis over a 0.003 % change has no
    distinct tick labels). Left panel, only when the method's global stage improved on its
    start: the grey-wolf pack's best eq. 13 fitness relative to its start [%] per iteration;
    when it did not (a pack seeded with the LM probe's estimate often does not), one line under
    the title says so with the fitness it kept. Units follow
    :attr:`IdentificationResult.weighting` and are stated in words.
    """
    global_stages = [s for s in result.stages if s.history_kind == "fitness"]
    lm_stages = [s for s in result.stages if s.history_kind == "cost"]
    improved = [s for s in global_stages if _gain(s).max() > 1e-9]
    panels: list[tuple[str, list[StageResult]]] = [("global", improved)] if improved else []
    if lm_stages:
        panels.append(("lm", lm_stages))
    width = 6.0 * max(len(panels), 1)
    seeded = any(t.name == "lm-probe" for t in result.stages)
    notes = [
        line
        for s in global_stages
        if s not in improved
        for line in textwrap.wrap(_no_gain_note(s, seeded), width=int(width * 16))
    ]
    line = 0.16  # [inch] per line of 8-point text
    layout = FixedLayout(width, 4.0 + line * len(notes), cols=max(len(panels), 1), left=1.0,
                         top=0.85 + line * len(notes), bottom=0.95, wgap=1.1)  # fmt: skip
    fig, axes = layout.figure()
    for ax, (kind, stages) in zip(axes[0], panels, strict=False):
        if kind == "global":
            _global_panel(ax, stages, _cost_units(result, squared=False))
        else:
            _lm_panel(ax, stages, _cost_units(result, squared=True))
        place_labels(fig, ax, y_left=0.6)
    for ax in axes[0][len(panels) :]:
        ax.set_axis_off()
    simulated = " (SIMULATED data)" if result.identification.is_simulated else ""
    fig.suptitle(
        f"Convergence of {result.method}, {len(result.identification)} identification rows{simulated}",
        fontsize=10,
        y=1 - 0.1 / layout.height,
        va="top",
    )
    for k, text in enumerate(notes):
        fig.text(0.5, 1 - (0.36 + line * k) / layout.height, text, ha="center", va="top", fontsize=8)
    return save_figure(fig, path)


def _gain(stage: StageResult) -> np.ndarray:
    """The global stage's improvement of its best fitness over its start [%], per iteration."""
    h = np.asarray(stage.history, dtype=float)
    return 100.0 * (h[0] - h) / h[0] if h[0] > 0 else np.zeros_like(h)


def _no_gain_note(stage: StageResult, seeded: bool) -> str:
    """One line: the global stage found nothing better than its start, with the fitness it kept."""
    note = (
        f"{stage.name}: no improvement over its start (best eq. 13 fitness {stage.history[0]:.4g} throughout "
        f"{len(stage.history) - 1} iterations; {stage.note})"
    )
    return note + ("; its pack starts from the LM probe's estimate, which it could not better" if seeded else "")


def _global_panel(ax: Axes, stages: Sequence[StageResult], units: str) -> None:
    """The global stages' improvement of the best fitness over their start [%]."""
    axes_title(ax, f"global stage: best wolf against its start\n(fitness in {units})")
    for s in stages:
        h = np.asarray(s.history, dtype=float)
        ax.plot(np.arange(len(h)), _gain(s), "-", label=f"{s.name}: {h[0]:.4g} -> {h[-1]:.4g} ({s.note})")
    ax.set_xlabel("iteration")
    ax.set_ylabel("improvement of the best eq. 13 fitness\nover the stage's start [%]")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")


def _lm_panel(ax: Axes, stages: Sequence[StageResult], units: str) -> None:
    """Least-squares cost per accepted LM step, each run's start and end in its label.

    On a log axis where the costs span more than a factor of 10; else, as the share [%] by
    which each cost exceeds the lowest one, on a linear axis (a log axis over a 0.003 % change
    would repeat one tick label) spanning at least +-0.5 %.
    """
    values = np.concatenate([np.asarray(s.history, dtype=float) for s in stages])
    lowest = float(values.min())
    log = lowest > 0 and values.max() > 10 * lowest
    if not log and lowest > 0 and values.max() - lowest < 1e-5 * lowest:
        ax.set_ylim(-0.5, 0.5)  # flat to 0.001 %: a fixed span, not the autoscale of rounding noise
    for s in stages:
        h = np.asarray(s.history, dtype=float)
        shown = h if log or lowest <= 0 else 100.0 * (h - lowest) / lowest
        ax.plot(np.arange(len(h)), shown, "o-", ms=3, label=f"{s.name}: {h[0]:.5g} -> {h[-1]:.5g} ({s.note})")
    ax.set_xlabel("accepted Levenberg-Marquardt step")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if log:
        log_ticks(ax, "y", values)
        ax.set_ylabel("sum of squared residuals, log scale")
    else:
        linear_ticks(ax.yaxis)
        ax.set_ylabel(f"cost above the lowest ({lowest:.6g}) [%]")
    axes_title(ax, f"Levenberg-Marquardt\n(cost in {units})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")


# ---------------------------------------------------------------------- a result's plots
def write_result_plots(result: IdentificationResult, folder: str | Path) -> list[Path]:
    """Write every plot of a calibration into ``folder``; returns the files written.

    ``pose_errors_identification.png`` and ``pose_errors_validation.png`` (per-pose position
    and attitude errors before and after, the paper's Figs. 4-5), ``histograms_identification.png``
    and ``histograms_validation.png``, ``workspace_errors.png`` (error against the tool's
    distance from the base) and ``convergence.png``. The validation files are written only when
    the result has a validation set. Each set's errors are computed once, for all its figures,
    which are then drawn side by side (:func:`pincal.view.processes.draw_in_processes`).
    For rows of fixed features (a sensor's targets), ``feature_spread.png`` too
    (:mod:`pincal.view.kind_plots`).
    """
    folder = Path(folder)
    sets = [("identification", result.identification)]
    if result.validation is not None:
        sets.append(("validation", result.validation))
    errors = [(name, mset, _before_after(result, mset)) for name, mset in sets]
    from pincal.view.kind_plots import write_kind_plots  # the fixed features of a kind that has them

    jobs: list[Job] = []
    for name, mset, both in errors:
        for stem, draw in (("pose_errors", _pose_errors_figure), ("histograms", _histograms_figure)):
            jobs.append(partial(one_figure, draw, result, mset, name, both, folder / f"{stem}_{name}.png"))
    jobs.append(partial(one_figure, _workspace_figure, result, errors, folder / "workspace_errors.png"))
    jobs.append(partial(one_figure, plot_stage_convergence, result, folder / "convergence.png"))
    jobs.append(partial(write_kind_plots, result, folder))
    return draw_in_processes(jobs)  # side by side in forked processes where that is safe
