"""Kinds of measurement: what a row says about the tool pose (:mod:`.base` is the interface).

- :class:`BaseFrame` (``frame="base"``): tool points or poses measured in the robot's base frame;
- :class:`TrackerFrame` (``frame="tracker"``): the same in a tracker's own frame, its placement
  estimated;
- :class:`HandSensor` (``frame="hand"``): fixed targets read by a sensor on the tool, its
  mounting and the targets estimated;
- :class:`TouchProbe` (``frame="probe"``): rows without a reading, a tool point on fixed points,
  spheres and planes and ball-bar pairs; :class:`BallBar` (``frame="ball-bar"``): pairs only.

Each also says what the view draws (:class:`Drawing`, :mod:`.drawing`) and gives simulated rows
at candidate configurations for choosing poses (:class:`CandidateRows`).

:func:`make_kind` builds the kind a ``frame`` names; a new kind is a new module here and a line
in :data:`KINDS`.
"""

from __future__ import annotations

from typing import Any

from pincal.exceptions import InputError
from pincal.identification.kinds.ball_bar import BallBar
from pincal.identification.kinds.base import (
    CandidateRows,
    ChainTerm,
    KindLayout,
    Linearisation,
    MeasurementKind,
    ResidualBlock,
)
from pincal.identification.kinds.drawing import Drawing, Feature
from pincal.identification.kinds.fixed_frame import BaseFrame, TrackerFrame
from pincal.identification.kinds.hand import HandSensor
from pincal.identification.kinds.probe import TouchProbe
from pincal.measurements.sets import MeasurementSet

#: The kind of each ``frame``.
KINDS: dict[str, type[MeasurementKind]] = {
    "base": BaseFrame,
    "tracker": TrackerFrame,
    "hand": HandSensor,
    "probe": TouchProbe,
    "ball-bar": BallBar,
}

__all__ = [
    "KINDS",
    "BallBar",
    "BaseFrame",
    "CandidateRows",
    "ChainTerm",
    "Drawing",
    "Feature",
    "HandSensor",
    "KindLayout",
    "Linearisation",
    "MeasurementKind",
    "ResidualBlock",
    "TouchProbe",
    "TrackerFrame",
    "make_kind",
]


def make_kind(frame: str, measurements: MeasurementSet, **options: Any) -> MeasurementKind:
    """The measurement kind called ``frame`` on ``measurements``, with its options (start values).

    Options a kind does not take are ignored when None, refused otherwise.

    Raises:
        InputError: an unknown frame, or an option the kind does not take.
    """
    if frame not in KINDS:
        raise InputError(f"unknown frame {frame!r}; choose one of {', '.join(KINDS)}")
    kind = KINDS[frame]
    return kind.from_options(measurements, **options)
