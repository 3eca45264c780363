r"""A ball bar (or any gauge of known length): pairs of rows whose tool points lie a known distance apart.

Each pair of rows (a ``"pair"`` feature, :mod:`pincal.measurements.features`) is one placement of
the bar, one row with the tool point in each of its two sockets: :math:`r = L - |x_a - x_b|` [m]
with :math:`x = T t`. :class:`BallBar` is :class:`~pincal.identification.kinds.probe.TouchProbe`
(which holds the residual, its derivatives and the start values) restricted to such rows, under
its own name; ``frame="probe"`` takes the same rows mixed with points, spheres and planes. The
pair's length fixes the scale; nothing fixes the base frame (a pair does not say where the bar
stood).
"""

from __future__ import annotations

from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.kinds.contact_geometry import FeatureGeometry
from pincal.identification.kinds.probe import TouchProbe
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet


class BallBar(TouchProbe):
    """Ball-bar pairs only (``frame="ball-bar"``); arguments as :class:`~pincal.identification.kinds.probe.TouchProbe`.

    Raises:
        InputError: rows that touch a point, sphere or plane (use ``frame="probe"`` for those).
    """

    name = "ball-bar"

    def __init__(
        self,
        measurements: MeasurementSet,
        tool_points: ArrayLike | None = None,
        estimate_points: bool = True,
        start: dict[str, FeatureGeometry] | None = None,
        nominal: PoeModel | None = None,
        *,
        whole_pairs: bool = True,
    ) -> None:
        others = sorted({f.kind for f in measurements.features if f.kind != "pair"})
        if others:
            raise InputError(
                f"{measurements.source}: frame 'ball-bar' takes pairs only; these rows also touch "
                f"{', '.join(others)} features: use frame 'probe'"
            )
        super().__init__(measurements, tool_points, estimate_points, start, nominal, whole_pairs=whole_pairs)

    @classmethod
    def candidate_options(cls) -> tuple[str, ...]:
        """``tool_points`` ``(3,)`` [m], ``length_m`` [m] (the bar's) and ``tolerance_m`` [m]: no other features."""
        return ("tool_points", "length_m", "tolerance_m")

    def describe(self) -> str:
        """What the rows measure."""
        return f"ball-bar pairs ({len(self.layout.item_rows)} pairs of tool points a known distance apart), no readings"
