"""The predicted tool point of a touch probe at given configurations (its predicted accuracy)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pincal.identification.kinds.base import ChainTerm, KindLayout, Linearisation, MeasurementKind, ResidualBlock
from pincal.identification.kinds.probe_index import ProbeKind
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet


class ToolPointRows(MeasurementKind):
    """The tool point of a :class:`TouchProbe` at given configurations, with its nuisance layout (3 components per row).

    The residual is :math:`-x_j = -T_j t`: its derivatives are those of the predicted tool point,
    whose propagated covariance is the predicted accuracy
    (:func:`~pincal.identification.uncertainty.parameter_uncertainty`), stated after a rigid
    alignment (and a scale, for data without a length: :attr:`aligned`): the data fix neither.

    Args:
        probe: the kind whose tool point and layout are used.
        Q: ``(N, n)`` configurations.
    """

    name = "probe"
    fixes_base = False
    fixes_scale = False

    def __init__(self, probe: ProbeKind, Q: Array) -> None:
        super().__init__(MeasurementSet(np.asarray(Q, dtype=float), np.zeros((len(Q), 3))))
        self.probe = probe
        self._layout = KindLayout.rows(len(Q), 3, (False, False, False), None)
        self.aligned = ("rigid",) if probe.fixes_scale else ("rigid", "scale")

    @property
    def param_names(self) -> tuple[str, ...]:
        """The probe's."""
        return self.probe.param_names

    @property
    def param_units(self) -> tuple[str, ...]:
        """The probe's."""
        return self.probe.param_units

    @property
    def layout(self) -> KindLayout:
        """One item of 3 components per configuration."""
        return self._layout

    def residuals(self, T: Array, nu: Array) -> Array:
        """``(..., 3 N)``: minus the tool point of every row."""
        t = self.probe.geometry(np.asarray(nu, dtype=float))[0]
        x = np.einsum("...nij,...j->...ni", T[..., :3, :3], t) + T[..., :3, 3]
        return -x.reshape(x.shape[:-2] + (-1,))

    def errors(self, T: Array, nu: Array) -> tuple[Array, Array | None]:
        """Minus the tool points ``(..., N, 3)``."""
        r = self.residuals(T, nu)
        return r.reshape(r.shape[:-1] + (-1, 3)), None

    def linearise(self, T: Array, nu: Array) -> Linearisation:
        r""":math:`-[I, -[x]_\times]` per row, :math:`-R_j` for the tool point."""
        t = self.probe.geometry(np.asarray(nu, dtype=float))[0]
        R = T[:, :3, :3]
        x = R @ t + T[:, :3, 3]
        G = -np.concatenate([np.broadcast_to(np.eye(3), (len(x), 3, 3)), -lie.hat3(x)], axis=2)
        J = np.zeros((len(x), 3, self.n_params))
        if self.probe.estimate_points:
            J[:, :, :3] = -R
        block = ResidualBlock(0, len(x), 3, (ChainTerm(None, G),))
        return Linearisation(-x.reshape(-1), (block,), J.reshape(-1, self.n_params))

    def with_measurements(self, measurements: MeasurementSet) -> ToolPointRows:
        """The tool point at the rows' configurations."""
        return ToolPointRows(self.probe, measurements.joints)

    def started(self, nominal: PoeModel) -> ToolPointRows:
        """Itself (the probe's start values)."""
        return self

    def state(self, nu: Array) -> dict[str, Any]:
        """The probe's."""
        return self.probe.state(nu)
