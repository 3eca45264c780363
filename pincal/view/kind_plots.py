"""Plots of the fixed features a calibration's rows measure (a sensor's targets, a probe's features).

For a kind whose drawing has fixed features (:class:`~pincal.identification.kinds.drawing.Drawing`),
``feature_spread.png``: per summary (a feature, or every placement of a ball bar together:
:attr:`Drawing.summaries <pincal.identification.kinds.drawing.Drawing.summaries>`) the *spread*,
the RMS distance of the predicted points to where they should be (a target's centre; a sphere's
or a plane's surface; a bar's far end), nominal against calibrated, identification and validation
rows apart; and per item that distance (for a sensor on the hand the predicted target position
against its centre, for a probe the predicted tool point against its feature: the error the
report counts), items grouped by summary. Both models as the report has them: the nominal
kinematics with the kind's quantities fitted to it (the "before"), the calibrated one with its
own. Kinds without features (a tracker) get none. Laid out as every pincal figure is
(:mod:`pincal.view.figures`: fixed margins, plain log ticks, the legend below), units in words,
SIMULATED in the title.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

from pincal.identification.kinds.drawing import Drawing
from pincal.identification.kinds.model_drawing import model_drawing
from pincal.identification.result import IdentificationResult
from pincal.view.figures import FixedLayout, LegendEntry, axes_title, legend_below, log_ticks, place_labels, save_figure
from pincal.view.style import CALIBRATED_COLOUR, NOMINAL_COLOUR

#: The file :func:`write_kind_plots` writes.
FEATURE_SPREAD_PNG = "feature_spread.png"

_COLOURS = {"nominal": f"#{NOMINAL_COLOUR:06x}", "calibrated": f"#{CALIBRATED_COLOUR:06x}"}
_SETS = ("identification", "validation")


def result_drawings(result: IdentificationResult) -> dict[str, Drawing]:
    """The nominal and calibrated drawings of a result's identification rows, then its validation rows (base frame)."""
    problem = result.problem
    nominal = result.nominal_parameters if result.nominal_parameters is not None else problem.zero()
    out = {}
    for name, p in (("nominal", nominal), ("calibrated", result.full_parameters)):
        out[name] = model_drawing(problem.kind, problem.nuisance(p), problem.poe(p), result.validation)
    return out


def _positive(values: np.ndarray) -> np.ndarray:
    """Values for a log axis: exact zeros (and nan) drawn at a tenth of the smallest positive value."""
    positive = values[values > 0]
    return np.maximum(np.nan_to_num(values, nan=0.0), positive.min() / 10 if len(positive) else 1e-12)


def _spread_panel(ax: Axes, drawings: dict[str, Drawing], validation: np.ndarray) -> list[LegendEntry]:
    """Grouped bars: per summary and set, each model's RMS distance of the predicted points to it [mm]."""
    summaries = drawings["calibrated"].summaries
    sets = [(name, rows) for name, rows in zip(_SETS, (~validation, validation), strict=True) if rows.any()]
    width = 0.8 / (2 * len(sets))
    x = np.arange(len(summaries))
    shown, entries, k = [], [], 0
    for set_name, rows in sets:
        for model, drawing in drawings.items():
            errors = drawing.errors_m() * 1e3
            names, of = drawing.summaries, drawing.summary_of
            values = []
            for summary in summaries:
                mine = rows & (of == names.index(summary)) if summary in names else np.zeros_like(rows)
                values.append(float(np.sqrt(np.mean(errors[mine] ** 2))) if mine.any() else np.nan)
            heights = _positive(np.array(values))
            shown.append(heights)
            alpha = 1.0 if set_name == "identification" else 0.55
            label = f"{model} model, {set_name} rows"
            bars = ax.bar(x - 0.4 + width * (k + 0.5), heights, width, color=_COLOURS[model], label=label,
                          hatch=None if set_name == "identification" else "//", alpha=alpha)  # fmt: skip
            ax.bar_label(bars, labels=[f"{v:.3g}" for v in values], fontsize=6, padding=1)
            entries.append((label, {"color": _COLOURS[model], "lw": 6, "solid_capstyle": "butt", "alpha": alpha}))
            k += 1
    ax.set_xticks(x, list(summaries), fontsize=8, rotation=20 if len(summaries) > 4 else 0)
    heights = np.concatenate(shown)
    log_ticks(ax, "y", np.r_[heights, heights.min() / 4])  # room below the lowest bar, which starts at the axis
    ax.set_ylabel("RMS distance [mm], log scale")
    ax.grid(alpha=0.3, axis="y")
    return entries


def _rows_panel(ax: Axes, drawings: dict[str, Drawing], validation: np.ndarray, noun: str) -> list[LegendEntry]:
    """Per item, each model's distance of the predicted point to where it should be [mm], grouped by summary."""
    reference = drawings["calibrated"]
    order = np.lexsort((np.arange(reference.n_points), reference.summary_of))
    x = np.arange(1, len(order) + 1)
    shown, entries = [], []
    for model, drawing in drawings.items():
        errors = _positive(drawing.errors_m()[order] * 1e3)
        shown.append(errors)
        marker = "o" if model == "nominal" else "s"
        for set_name, rows in zip(_SETS, (~validation[order], validation[order]), strict=True):
            if rows.any():
                face = _COLOURS[model] if set_name == "identification" else "none"
                ax.scatter(x[rows], errors[rows], s=12, marker=marker, facecolors=face, edgecolors=_COLOURS[model],
                           linewidths=0.7)  # fmt: skip
                style = {"ls": "none", "marker": marker, "ms": 4, "mfc": face, "mec": _COLOURS[model], "mew": 0.7}
                entries.append((f"{model} model, {set_name} items", {"color": _COLOURS[model], **style}))
    log_ticks(ax, "y", np.concatenate(shown))
    of = reference.summary_of[order]
    for k, summary in enumerate(reference.summaries):
        mine = np.flatnonzero(of == k)
        if len(mine):
            ax.axvline(mine[-1] + 1.5, color="0.6", lw=0.8)
            where = ((mine[0] + mine[-1]) / 2 + 1, 1.0)
            ax.annotate(summary, where, xycoords=("data", "axes fraction"), xytext=(0, 3), textcoords="offset points",
                        ha="center", fontsize=7)  # fmt: skip
    ax.set_xlim(0, len(order) + 1)
    ax.set_xlabel(f"item, grouped by {noun} (filled: identification, open: validation)")
    ax.set_ylabel(f"distance to the {noun} [mm], log scale")
    ax.grid(alpha=0.3)
    return entries


def plot_feature_spread(result: IdentificationResult, path: str | Path) -> Path | None:
    """Write ``feature_spread.png`` (module docstring); None, and nothing written, for a kind without features."""
    drawings = result_drawings(result)
    main = drawings["calibrated"]
    if not main.features:
        return None
    validation = main.rows >= len(result.identification)
    layout = FixedLayout(12.0, 4.9, cols=2, left=0.8, right=0.25, top=0.85, bottom=1.35, wgap=0.9)
    fig, axes = layout.figure()
    left, right = axes[0]
    noun = main.expected_label
    entries = _spread_panel(left, drawings, validation)
    entries += _rows_panel(right, drawings, validation, noun)
    axes_title(left, f"Spread: RMS distance of the predicted points to each {noun}")
    axes_title(right, f"Per item: the predicted point against its {noun}")
    right.title.set_y(1.06)  # above the summaries' names
    for ax in (left, right):
        place_labels(fig, ax, x_below=0.5 if ax is left and len(main.summaries) > 4 else 0.38)
    simulated = " (SIMULATED data)" if result.identification.is_simulated else ""
    fig.suptitle(
        f"{main.predicted_name.capitalize()} against the fixed {noun}s, nominal and calibrated ({result.method})"
        f"{simulated}",
        fontsize=10,
        y=1 - 0.12 / layout.height,
        va="top",
    )
    legend_below(fig, entries, ncol=4)
    return save_figure(fig, path)


def write_kind_plots(result: IdentificationResult, folder: str | Path) -> list[Path]:
    """The plots of the kind's fixed features into ``folder`` (``feature_spread.png``); none without features."""
    written = plot_feature_spread(result, Path(folder) / FEATURE_SPREAD_PNG)
    return [] if written is None else [written]
