"""Figures that lay themselves out without measuring their text: fixed grids, plain ticks, one draw.

matplotlib's layout engines (``constrained``, ``tight``, ``bbox_inches="tight"``) draw a figure
to measure every tick label and title, then draw it again; log axes label their ticks in math
text, laid out glyph by glyph. A pincal figure instead has a fixed grid of axes with margins in
inches (:class:`FixedLayout`), axis labels and titles at fixed offsets (:func:`place_labels`,
:func:`axes_title`), plain-number tick labels (:func:`log_ticks`, :func:`value_scale`) and a
legend at the bottom edge (:func:`legend_below`), so :func:`save_figure` renders it once with
Agg and writes the pixels as PNG itself (:func:`png_bytes`). Figures are made on matplotlib's
object API (``Figure`` on an Agg canvas); ``pyplot``, its global figure registry and its
backend machinery are never imported.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullLocator, ScalarFormatter

from pincal.files import replaced_on_success

#: Resolution of every PNG [dots per inch].
DPI = 110

#: zlib level of the PNG files: 1 is several times faster than zlib's default 6, for files about
#: 15 % larger (a plot is mostly flat colour, which compresses well at any level).
PNG_COMPRESSION = 1


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Draw a figure once with Agg and write it as PNG, whole or not at all (temporary file, then rename)."""
    path = Path(path)
    fig.set_dpi(DPI)
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba())[:, :, :3]  # an opaque figure: alpha is 255 everywhere
    data = png_bytes(pixels, PNG_COMPRESSION)
    with replaced_on_success(path, prefix="tmp", suffix=".png") as tmp:
        tmp.write_bytes(data)
    return path


def png_bytes(rgb: np.ndarray, level: int = PNG_COMPRESSION) -> bytes:
    """An 8-bit RGB image ``(height, width, 3)`` as a PNG file (W3C PNG specification, 3rd edition).

    The datastream is the signature, ``IHDR`` (width, height, bit depth 8, colour type 2: RGB, no
    interlace), one ``IDAT`` holding the zlib stream of the rows, each after filter byte 0
    (none), and ``IEND``; every chunk is its length, type, data and the CRC-32 of type and data
    (section 5.3). Pillow, which matplotlib saves through, tries the five row filters on every
    row of an RGB(A) image and keeps the best: for a plot that costs twice the compression itself
    and gives larger files than no filter at zlib level 1.
    """
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    height, width, channels = rgb.shape
    if channels != 3:
        raise ValueError(f"png_bytes takes (height, width, 3) RGB pixels, got {rgb.shape}")
    rows = np.zeros((height, 1 + 3 * width), dtype=np.uint8)  # column 0: filter type 0
    rows[:, 1:] = rgb.reshape(height, 3 * width)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    body = zlib.compress(rows.tobytes(), level)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", body) + chunk(b"IEND", b"")


# ---------------------------------------------------------------------- fixed layouts
@dataclass(frozen=True)
class FixedLayout:
    """A figure's size and the margins around its grid of axes [inch]; nothing is measured at draw time.

    Attributes:
        width, height: the figure.
        rows, cols: the grid of axes.
        left, right, top, bottom: margins between the grid and the figure's edges.
        hgap, wgap: gaps between rows and between columns of axes.
    """

    width: float
    height: float
    rows: int = 1
    cols: int = 1
    left: float = 0.9
    right: float = 0.25
    top: float = 0.5
    bottom: float = 0.6
    hgap: float = 0.45
    wgap: float = 0.8

    def figure(self) -> tuple[Figure, np.ndarray]:
        """A new figure on the Agg canvas and its ``(rows, cols)`` axes, placed by the margins."""
        fig = Figure(figsize=(self.width, self.height), dpi=DPI, facecolor="white")  # opaque: saved as RGB
        FigureCanvasAgg(fig)
        axes = fig.subplots(self.rows, self.cols, squeeze=False)
        axes_h = (self.height - self.top - self.bottom - (self.rows - 1) * self.hgap) / self.rows
        axes_w = (self.width - self.left - self.right - (self.cols - 1) * self.wgap) / self.cols
        fig.subplots_adjust(
            left=self.left / self.width,
            right=1 - self.right / self.width,
            top=1 - self.top / self.height,
            bottom=self.bottom / self.height,
            hspace=self.hgap / axes_h,
            wspace=self.wgap / axes_w,
        )
        return fig, axes


def place_labels(fig: Figure, ax: Axes, x_below: float = 0.38, y_left: float = 0.62) -> None:
    """Put the axis labels at fixed offsets from the axes [inch] (matplotlib would measure the tick labels)."""
    box = ax.get_position()
    width, height = box.width * fig.get_figwidth(), box.height * fig.get_figheight()
    ax.xaxis.set_label_coords(0.5, -x_below / height)
    ax.yaxis.set_label_coords(-y_left / width, 0.5)


def axes_title(ax: Axes, text: str, fontsize: float = 9) -> None:
    """An axes title just above the axes, at a fixed position."""
    ax.set_title(text, fontsize=fontsize, y=1.0, pad=4)


def plain_number(value: float, _position: object = None) -> str:
    """A tick label as a plain number (``0.02``, ``1e-05``): no math text to lay out."""
    return f"{value:g}"


def log_ticks(ax: Axes, which: str, values: Sequence[float] | np.ndarray, max_labels: int = 8) -> None:
    """A log ``which`` axis ("x" or "y") over the positive ``values``, with at most ``max_labels`` plain labels.

    The limits are the values' extremes widened by 5 % of their span in decades (at least a
    factor 1.1), so that only the ticks inside them are made (each tick is a few artists to make
    and draw): 1, 2 and 5 per decade where they fit, else every decade (every few decades for
    a wide span), at least two. No minor ticks. (A horizontal axis 4 inches wide holds about 6
    labels such as ``0.0005``; a vertical one 2.4 inches tall about 8.)
    """
    shown = np.asarray(values, dtype=float)
    shown = shown[np.isfinite(shown) & (shown > 0)]
    low, high = (float(shown.min()), float(shown.max())) if len(shown) else (0.1, 10.0)
    margin = max(1.1, (high / low) ** 0.05)
    low, high = low / margin, high * margin
    decades = np.arange(math.floor(math.log10(low)), math.ceil(math.log10(high)) + 1)
    ticks: np.ndarray = np.zeros(0)
    for subs in ((1.0, 2.0, 5.0), (1.0,)):
        ticks = np.array([m * 10.0**d for d in decades for m in subs])
        ticks = ticks[(ticks >= low) & (ticks <= high)]
        if len(ticks) <= max_labels:
            break
    else:
        ticks = ticks[:: math.ceil(len(ticks) / max_labels)]
    if len(ticks) < 2:  # a span of less than a factor 2.5: the values 1..9 per decade
        ticks = np.array([m * 10.0**d for d in decades for m in range(1, 10)])
        ticks = ticks[(ticks >= low) & (ticks <= high)][: max(max_labels, 2)]
    axis: Axis = ax.xaxis if which == "x" else ax.yaxis
    if which == "x":
        ax.set_xscale("log")
        ax.set_xlim(low, high)
    else:
        ax.set_yscale("log")
        ax.set_ylim(low, high)
    axis.set_major_locator(FixedLocator(ticks.tolist()))
    axis.set_minor_locator(NullLocator())
    axis.set_major_formatter(FuncFormatter(plain_number))


#: One legend entry: its label and the ``Line2D`` style of its sample (colour, line, marker, ...).
LegendEntry = tuple[str, dict[str, Any]]


def legend_below(fig: Figure, entries: Sequence[LegendEntry], ncol: int = 4, bottom: float = 0.12) -> None:
    """A legend at the figure's bottom edge, laid out without measuring it: fixed columns, rows of 0.2 inch.

    Each entry is a short sample line (with its marker) and its label, left-aligned in a column
    of equal width (the figure's width over ``ncol``); the last row sits ``bottom`` inches above
    the edge. matplotlib's own legend measures every label to pack its box.
    """
    width, height = fig.get_figwidth(), fig.get_figheight()
    columns = min(ncol, len(entries)) or 1
    rows = math.ceil(len(entries) / columns)
    for k, (label, style) in enumerate(entries):
        row, column = divmod(k, columns)
        x = (0.3 + column * (width - 0.6) / columns) / width  # [figure fraction]
        y = (bottom + 0.2 * (rows - 1 - row) + 0.06) / height
        sample = Line2D(
            [x, x + 0.15 / width, x + 0.3 / width], [y, y, y], transform=fig.transFigure, markevery=[1], **style
        )
        fig.add_artist(sample)
        fig.text(x + 0.38 / width, y, label, fontsize=8, va="center", ha="left")


def linear_ticks(axis: Axis, nbins: int = 6) -> None:
    """Ticks of a linear axis labelled as plain numbers: no offset (``+1.13e-2``) and no power of ten."""
    formatter = ScalarFormatter(useOffset=False)
    formatter.set_scientific(False)
    axis.set_major_formatter(formatter)
    axis.set_major_locator(MaxNLocator(nbins=nbins))


def value_scale(ax: Axes, values: np.ndarray) -> bool:
    """The y axis on a log scale where the values span more than a factor of 10, else linear; True for log.

    A log axis over a small relative change has no distinct tick labels (over 0.003 % every
    label reads the same); the linear one gets plain labels (:func:`linear_ticks`).
    """
    values = np.asarray(values, dtype=float)
    positive = values[values > 0]
    if len(positive) and positive.max() > 10 * positive.min():
        log_ticks(ax, "y", positive)
        return True
    linear_ticks(ax.yaxis)
    return False
