"""The legend over the view: colours, both magnification factors, the fixed features' spread, the data's origin."""

from __future__ import annotations

import html

from pincal.view.features import spread_lines
from pincal.view.page import gradient_css
from pincal.view.scene import CalibrationScene
from pincal.view.style import (
    CALIBRATED_COLOUR,
    CALIBRATED_ERROR_COLOUR,
    MEASURED_COLOUR,
    NOMINAL_COLOUR,
    NOMINAL_ERROR_COLOUR,
)


def _item(colour: int, text: str, shape: str = "swatch") -> str:
    return f'<div><span class="{shape}" style="background:#{colour:06x}"></span>{html.escape(text)}</div>'


def legend_html(scene: CalibrationScene, error_range_m: tuple[float, float]) -> str:
    """The legend's HTML (escaped), the error tips' colour scale from ``error_range_m`` [m] (low, high)."""
    s = scene
    main = s.main
    lines = [f"<div><b>{html.escape(s.title)}</b></div>"]
    if s.simulated:
        lines.append('<div class="simulated">SIMULATED data, not real measurements</div>')
    if s.calibrated is not None:
        lines.append(_item(CALIBRATED_COLOUR, "calibrated robot (true scale)"))
        lines.append(_item(NOMINAL_COLOUR, f"nominal robot (ghost): its kinematic errors x{s.factor:g}"))
    else:
        lines.append(_item(NOMINAL_COLOUR, "nominal robot"))
    if main.features:
        noun = f"fixed {main.expected_label}s"
        if s.calibrated is not None:
            lines.append(_item(CALIBRATED_COLOUR, f"{noun} as calibrated (solid), as nominal (ghost)", "dot"))
        else:
            lines.append(_item(NOMINAL_COLOUR, f"{noun} as fitted with the nominal model", "dot"))
        lines += [f"<div>{html.escape(line)} (true scale)</div>" for line in spread_lines(s)]
    lines.append(_item(MEASURED_COLOUR, f"this pose: {main.expected_name}", "dot"))
    for name in s.models:
        colour = NOMINAL_ERROR_COLOUR if name == "nominal" else CALIBRATED_ERROR_COLOUR
        what = f"{name} model's prediction" if not main.features else f"{name} model: {main.predicted_name}"
        lines.append(_item(colour, f"{what}, its error x{s.factor_of(name):g}", "dot"))
    low, high = error_range_m
    lines.append(
        f"<div>all {s.n_configurations} poses (faint): each row's {html.escape(main.expected_name)} (validation "
        "lighter), error vectors, tips coloured by error size:</div>"
        f'<div class="scale"><span>{low * 1e3:.3g} mm</span><span class="bar" style="background:'
        f'{gradient_css()}"></span><span>{high * 1e3:.3g} mm</span> (log scale)</div>'
    )
    lines.append("<div>Open Controls, Scene, meshcat, pincal to hide or show each layer</div>")
    return "\n".join(lines)
