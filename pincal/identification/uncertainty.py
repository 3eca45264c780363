r"""Uncertainty of the identified parameters and the accuracy it predicts over the workspace.

At the solution, with :math:`J` the Jacobian of the weighted residuals over the free
parameters, m residuals and n free parameters, the covariance of the estimate is

.. math:: C = \hat\sigma_0^2 (J^T J)^{-1}, \qquad \hat\sigma_0^2 = \frac{|r|^2}{m - n},

(:math:`\hat\sigma_0` is the a-posteriori standard deviation of unit weight: about 1 when the
weighting gives the true measurement sigmas). The predicted accuracy over the workspace propagates
:math:`C` to the position of the measured point (the first reflector) in the measurement frame at random
configurations drawn uniformly inside the range of the identification data's joint values:
:math:`\Sigma_x = J_x C J_x^T`, reported as the RMS 3-D error :math:`\sqrt{\mathrm{tr}\,\Sigma_x}`
(mean and 95th percentile over the configurations, mm). It is the error the calibrated model
itself is expected to make because of measurement noise, not counting unmodelled effects. For
data that fix no frame (a touch probe: :attr:`~pincal.identification.kinds.base.MeasurementKind.aligned`),
it is stated after the best rigid alignment of the predicted points (and scale, without a length).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pincal.identification.identifiability import FreeParameters
from pincal.identification.residuals import CalibrationProblem, Weighting
from pincal.kinematics.lie import Array


@dataclass(frozen=True, eq=False)
class Uncertainty:
    """Standard deviations of the parameters and the accuracy they predict.

    Attributes:
        parameter_std: ``(B,)`` standard deviation per parameter (SI; NaN for fixed ones).
        sigma0: a-posteriori standard deviation of unit weight (weighted-residual units).
        dof: degrees of freedom, residuals minus free parameters.
        predicted_mean_mm: mean over the workspace of the predicted RMS position error [mm].
        predicted_p95_mm: its 95th percentile [mm].
        n_workspace: configurations the prediction was averaged over.
    """

    parameter_std: Array
    sigma0: float
    dof: int
    predicted_mean_mm: float
    predicted_p95_mm: float
    n_workspace: int

    def to_dict(self, names: tuple[str, ...]) -> dict[str, object]:
        """JSON-ready dict (NaN standard deviations of fixed parameters become null)."""
        return {
            "sigma0": self.sigma0,
            "dof": self.dof,
            "predicted_position_error_mm": {
                "mean": self.predicted_mean_mm,
                "p95": self.predicted_p95_mm,
                "n_configurations": self.n_workspace,
                "meaning": "RMS 3-D error of the calibrated model's point from measurement noise alone",
            },
            "parameter_std": {
                n: (None if np.isnan(s) else float(s)) for n, s in zip(names, self.parameter_std, strict=True)
            },
        }


def parameter_uncertainty(
    free: FreeParameters,
    q: ArrayLike,
    n_workspace: int = 1000,
    rng: np.random.Generator | int | None = 0,
    jacobian: tuple[Array, Array] | None = None,
) -> Uncertainty:
    """Covariance of the free parameters at ``q`` and the position accuracy it predicts.

    Args:
        free: the problem over its free parameters.
        q: the estimate (free parameters).
        n_workspace: configurations for the workspace prediction.
        rng: generator or seed for those configurations.
        jacobian: ``(r, J)`` of ``free`` at ``q`` if already computed (e.g. by the last LM step).
    """
    problem = free.problem
    r, J = free.jacobian(q) if jacobian is None else jacobian
    m, n = J.shape
    dof = max(m - n, 1)
    sigma0_sq = float(r @ r) / dof
    cov = sigma0_sq * np.linalg.pinv(J.T @ J)
    std = np.full(problem.n_params, np.nan)
    std[free.index] = np.sqrt(np.clip(np.diag(cov), 0.0, None))

    rng = np.random.default_rng(rng)
    Qd = problem.measurements.joints
    Q = rng.uniform(Qd.min(axis=0), Qd.max(axis=0), size=(n_workspace, Qd.shape[1]))
    # The prediction's sensitivity is the problem's own (the tracker block included, so that a
    # base-frame error absorbed by the tracker frame is not counted): the Jacobian of position-only
    # rows of the measured point at these configurations, unweighted (MeasurementKind.workspace).
    kind = problem.kind.workspace(Q)
    if kind is None:
        return Uncertainty(std, float(np.sqrt(sigma0_sq)), dof, float("nan"), float("nan"), 0)
    workspace = CalibrationProblem(problem.error_model, kind, Weighting(), compliance=problem.compliance)
    r, Jw = workspace.jacobian(free.expand(q))
    s_p, _ = Weighting().scales
    Jf = (Jw[:, free.index] / s_p).reshape(n_workspace, 3, -1)
    if kind.aligned:  # stated after the best rigid (and scale) alignment: those motions are not errors
        Jf = _aligned(Jf, -r.reshape(n_workspace, 3) / s_p, "scale" in kind.aligned)
    trace = np.einsum("nib,nib->n", Jf @ cov, Jf)  # trace(J_n cov J_n^T) per configuration, one matmul
    rms_mm = np.sqrt(np.clip(trace, 0.0, None)) * 1e3
    return Uncertainty(
        parameter_std=std,
        sigma0=float(np.sqrt(sigma0_sq)),
        dof=dof,
        predicted_mean_mm=float(rms_mm.mean()),
        predicted_p95_mm=float(np.percentile(rms_mm, 95)),
        n_workspace=n_workspace,
    )


def _aligned(Jf: Array, x: Array, scale: bool) -> Array:
    r"""Sensitivities ``(N, 3, n)`` of points ``x`` ``(N, 3)`` less the part a rigid (and scale) alignment removes.

    The fields of a small alignment are :math:`\delta x_j = a + \omega\times(x_j - \bar x)
    (+\ s\,(x_j - \bar x))`; the columns are projected on their orthogonal complement in the
    :math:`3N` stacked coordinates, so that :math:`\mathrm{tr}\,\Sigma` is the error left after
    a least-squares alignment (to first order).
    """
    N = len(x)
    c = x - x.mean(axis=0)
    fields = [np.tile(np.eye(3)[k], N) for k in range(3)]
    fields += [np.cross(np.eye(3)[k], c).reshape(-1) for k in range(3)]
    if scale:
        fields.append(c.reshape(-1))
    F = np.array(fields).T  # (3N, 6 or 7)
    flat = Jf.reshape(3 * N, -1)
    return (flat - F @ np.linalg.lstsq(F, flat, rcond=None)[0]).reshape(Jf.shape)
