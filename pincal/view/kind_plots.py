"""Plots of the fixed features a calibration's rows measure (a sensor's targets; a probe's sphere or plane).

For a kind whose drawing has fixed features (:class:`~pincal.identification.kinds.drawing.Drawing`),
``feature_spread.png``: per feature the *spread*, the RMS distance of the predicted points to
where they should be (a target's centre), nominal against calibrated, identification and
validation rows apart; and per row that distance (for a sensor on the hand: the predicted
target position against its centre, the error the report counts), rows grouped by feature. Both
models as the report has them: the nominal kinematics with the kind's quantities fitted to it
(the "before"), the calibrated one with its own. Kinds without features (a tracker) get none.
Fixed layout (no constrained layout), log axes, units in words, SIMULATED in the title.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from pincal.files import replaced_on_success  # noqa: E402
from pincal.identification.kinds.drawing import Drawing, model_drawing  # noqa: E402
from pincal.identification.result import IdentificationResult  # noqa: E402
from pincal.view.style import CALIBRATED_COLOUR, NOMINAL_COLOUR  # noqa: E402

#: The file :func:`write_kind_plots` writes.
FEATURE_SPREAD_PNG = "feature_spread.png"

_COLOURS = {"nominal": f"#{NOMINAL_COLOUR:06x}", "calibrated": f"#{CALIBRATED_COLOUR:06x}"}


def result_drawings(result: IdentificationResult) -> dict[str, Drawing]:
    """The nominal and calibrated drawings of a result's identification rows, then its validation rows (base frame).

    Raises:
        NotImplementedError: a kind that has no drawing.
    """
    problem = result.problem
    nominal = result.nominal_parameters if result.nominal_parameters is not None else problem.zero()
    out = {}
    for name, p in (("nominal", nominal), ("calibrated", result.full_parameters)):
        out[name] = model_drawing(problem.kind, problem.nuisance(p), problem.poe(p), result.validation)
    return out


def _positive(values: np.ndarray) -> np.ndarray:
    """Values for a log axis: exact zeros drawn at a tenth of the smallest positive value."""
    positive = values[values > 0]
    return np.maximum(values, positive.min() / 10 if len(positive) else 1e-12)


def _log_axis(ax: Axes) -> None:
    """A log y axis whose ticks read as plain numbers (0.2, 1, 5)."""
    ax.set_yscale("log")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.1e}"[0] in "25" else ""))


def _spread_panel(ax: Axes, drawings: dict[str, Drawing], validation: np.ndarray, label: str) -> None:
    """Grouped bars: per feature and set, each model's RMS distance of the predicted points to it [mm]."""
    features = drawings["calibrated"].features
    sets = [("identification", ~validation)] + ([("validation", validation)] if validation.any() else [])
    width = 0.8 / (2 * len(sets))
    x = np.arange(len(features))
    k = 0
    for set_name, rows in sets:
        for model, drawing in drawings.items():
            errors = drawing.errors_m() * 1e3
            labels = [f.label for f in drawing.features]
            values = []
            for feature in features:
                mine = rows & (drawing.features_of == labels.index(feature.label))
                values.append(float(np.sqrt(np.mean(errors[mine] ** 2))) if mine.any() else np.nan)
            bars = ax.bar(
                x - 0.4 + width * (k + 0.5),
                _positive(np.array(values)),
                width,
                color=_COLOURS[model],
                alpha=1.0 if set_name == "identification" else 0.55,
                hatch=None if set_name == "identification" else "//",
                label=f"{model} model, {set_name} rows",
            )
            ax.bar_label(bars, labels=[f"{v:.3g}" for v in values], fontsize=6, padding=1)
            k += 1
    ax.set_xticks(x, [f"{label} {f.label}" for f in features])
    _log_axis(ax)
    ax.set_ylabel("RMS distance [mm], log scale")
    ax.set_title(f"Spread: RMS distance of the predicted points to each {label}", fontsize=9)
    ax.grid(alpha=0.3, axis="y", which="both")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)


def _rows_panel(ax: Axes, drawings: dict[str, Drawing], validation: np.ndarray, label: str) -> None:
    """Per row, each model's distance of the predicted point to where it should be [mm], rows grouped by feature."""
    reference = drawings["calibrated"]
    order = np.lexsort((np.arange(reference.n_points), reference.features_of))
    x = np.arange(1, len(order) + 1)
    for model, drawing in drawings.items():
        errors = _positive(drawing.errors_m()[order] * 1e3)
        marker = "o" if model == "nominal" else "s"
        for set_name, rows in (("identification", ~validation[order]), ("validation", validation[order])):
            if rows.any():
                face = _COLOURS[model] if set_name == "identification" else "none"
                edge = _COLOURS[model]
                ax.scatter(x[rows], errors[rows], s=12, marker=marker, facecolors=face, edgecolors=edge, linewidths=0.7)
    features = reference.features_of[order]
    for f, feature in enumerate(reference.features):
        mine = np.flatnonzero(features == f)
        if len(mine):
            ax.axvline(mine[-1] + 1.5, color="0.6", lw=0.8)
            where = ((mine[0] + mine[-1]) / 2 + 1, 1.0)
            ax.annotate(f"{label} {feature.label}", where, xycoords=("data", "axes fraction"), ha="center", fontsize=7)
    _log_axis(ax)
    ax.set_xlim(0, len(order) + 1)
    ax.set_xlabel(f"row, grouped by {label} (filled: identification, open: validation)")
    ax.set_ylabel(f"distance to the {label} [mm], log scale")
    ax.set_title(f"Per row: the predicted point against its {label}", fontsize=9, pad=14)
    ax.grid(alpha=0.3, which="both")


def plot_feature_spread(result: IdentificationResult, path: str | Path) -> Path | None:
    """Write ``feature_spread.png`` (module docstring); None, and nothing written, for a kind without features."""
    try:
        drawings = result_drawings(result)
    except NotImplementedError:
        return None
    main = drawings["calibrated"]
    if not main.features:
        return None
    n_identification = len(result.identification)
    validation = main.rows >= n_identification
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.4), gridspec_kw={"width_ratios": [1, 1.6]})
    fig.subplots_adjust(left=0.06, right=0.985, bottom=0.24, top=0.84, wspace=0.2)
    _spread_panel(left, drawings, validation, main.expected_label)
    _rows_panel(right, drawings, validation, main.expected_label)
    simulated = " (SIMULATED data)" if result.identification.is_simulated else ""
    fig.suptitle(
        f"{main.predicted_name.capitalize()} against the fixed {main.expected_label}s, nominal and calibrated "
        f"({result.method}){simulated}",
        fontsize=10,
    )
    return _save(fig, path)


def _save(fig: Any, path: str | Path) -> Path:
    """Write a figure as PNG whole or not at all, and close it."""
    path = Path(path)
    with replaced_on_success(path, prefix="tmp", suffix=".png") as tmp:
        try:
            fig.savefig(tmp, dpi=110)
        finally:
            plt.close(fig)
    return path


def write_kind_plots(result: IdentificationResult, folder: str | Path) -> list[Path]:
    """The plots of the kind's fixed features into ``folder`` (``feature_spread.png``); none without features."""
    written = plot_feature_spread(result, Path(folder) / FEATURE_SPREAD_PNG)
    return [] if written is None else [written]
