r"""The geometry of touched features: their parameters, and closed-form fits of points to them.

A feature is held by its absolute geometry (:class:`FeatureGeometry`: a centre, or a unit normal
:math:`n` and offset :math:`d` with the plane :math:`\{x: n\cdot x = d\}`) and estimated through
a minimal chart around a start value:

- a point or a sphere: the centre :math:`c = c_0 + \delta c` (3);
- a plane: :math:`n = m / |m|` with :math:`m = n_0 + a\,u_1 + b\,u_2` (:math:`u_1, u_2` an
  orthonormal basis of the plane orthogonal to :math:`n_0`), and :math:`d = d_0 + \delta d` (3
  parameters for the 3 degrees of freedom of a plane). :math:`a, b` are the tangents of the
  normal's tilt from :math:`n_0`, about radians when small. With :math:`P = I - n n^T`,
  :math:`\partial n / \partial(a, b) = P\,[u_1\ u_2] / |m|`.

The closed-form fits (:func:`fit_point`, :func:`fit_sphere`, :func:`fit_plane`, :func:`pivot_calibration`)
give the start values:

- the pivot calibration, :math:`R_j t - c = -p_j` linear in the tool point :math:`t` and the
  pivot :math:`c` (least squares over the rows; e.g. Yaniv, "Which pivot calibration?", SPIE
  2015, the "algebraic two-step" formulation);
- the algebraic sphere fit, :math:`2 x_j\cdot c + k = |x_j|^2` linear in :math:`c` and
  :math:`k = \rho^2 - |c|^2` (Kasa 1976), refined by Gauss-Newton on the geometric distance
  :math:`\rho - |x_j - c|` with the known radius;
- the plane fit by SVD: the normal is the right singular vector of the centred points with the
  smallest singular value, which minimises the sum of squared distances exactly (total least
  squares; Golub and Van Loan, Matrix Computations, section 6.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pincal.exceptions import InputError
from pincal.kinematics.lie import Array

#: Rows each kind needs for its closed-form fit (a sphere's algebraic fit has 4 unknowns).
MIN_ROWS = {"point": 1, "sphere": 4, "plane": 3, "pair": 2}


@dataclass(frozen=True)
class FeatureGeometry:
    r"""A feature in the base frame: a centre (point, sphere), or a plane's unit normal and offset.

    Attributes:
        kind: ``"point"``, ``"sphere"``, ``"plane"`` or ``"pair"``.
        centre: ``(3,)`` [m] for a point or sphere, else None.
        normal: ``(3,)`` unit normal of a plane, else None.
        offset: a plane's :math:`d` in :math:`n\cdot x = d` [m], else None.
    """

    kind: str
    centre: Array | None = None
    normal: Array | None = None
    offset: float | None = None

    def moved(self, X: Array) -> FeatureGeometry:
        r"""The same feature after the base frame moved by the rigid transform ``X`` (4x4): :math:`x \mapsto X x`."""
        R, p = X[:3, :3], X[:3, 3]
        if self.centre is not None:
            return FeatureGeometry(self.kind, centre=R @ self.centre + p)
        if self.normal is not None and self.offset is not None:
            n = R @ self.normal
            return FeatureGeometry(self.kind, normal=n, offset=self.offset + float(n @ p))
        return self

    def scaled(self, s: float) -> FeatureGeometry:
        """The same feature with every length times ``s`` (the centre, a plane's offset)."""
        if self.centre is not None:
            return FeatureGeometry(self.kind, centre=s * self.centre)
        if self.normal is not None and self.offset is not None:
            return FeatureGeometry(self.kind, normal=self.normal, offset=s * self.offset)
        return self

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: ``centre_m`` or ``normal`` and ``offset_m``."""
        if self.centre is not None:
            return {"centre_m": [float(v) for v in self.centre]}
        if self.normal is not None:
            return {"normal": [float(v) for v in self.normal], "offset_m": self.offset}
        return {}


def orthonormal_basis(n: Array) -> Array:
    """``(3, 2)``: two unit vectors orthogonal to the unit vector ``n`` and to each other."""
    helper = np.eye(3)[int(np.argmin(np.abs(n)))]
    u1 = np.cross(n, helper)
    u1 /= np.linalg.norm(u1)
    return np.stack([u1, np.cross(n, u1)], axis=1)


def chart_of_plane(start: FeatureGeometry, normal: Array, offset: float) -> Array:
    """The chart parameters ``(a, b, delta d)`` of a plane around the start plane (module docstring).

    A normal pointing away from the start's (``n . n0 < 0``) is the same plane with ``(-n, -d)``.
    """
    assert start.normal is not None and start.offset is not None
    n = np.asarray(normal, dtype=float)
    if n @ start.normal < 0:
        n, offset = -n, -offset
    m = n / (n @ start.normal)
    U = orthonormal_basis(start.normal)
    return np.array([m @ U[:, 0], m @ U[:, 1], offset - start.offset])


def fit_point(x: Array) -> Array:
    """The point nearest ``(M, 3)`` points in least squares: their mean."""
    return np.asarray(x, dtype=float).mean(axis=0)


def fit_plane(x: Array) -> tuple[Array, float]:
    """The plane nearest ``(M, 3)`` points (total least squares): unit normal and offset ``d`` with ``n . x = d``.

    Raises:
        InputError: fewer than 3 points or all on a line.
    """
    x = np.asarray(x, dtype=float)
    if len(x) < 3:
        raise InputError(f"a plane needs 3 or more points, got {len(x)}")
    mean = x.mean(axis=0)
    _, s, Vt = np.linalg.svd(x - mean, full_matrices=False)
    if s[1] < 1e-9 * max(s[0], 1e-300):
        raise InputError("the points touched on a plane lie on a line; the plane is undetermined")
    n = Vt[-1]
    return n, float(n @ mean)


def fit_sphere(x: Array, radius: float, iterations: int = 20) -> Array:
    """The centre of a sphere of known radius nearest ``(M, 3)`` points (algebraic fit, then Gauss-Newton).

    Raises:
        InputError: fewer than 4 points.
    """
    x = np.asarray(x, dtype=float)
    if len(x) < 4:
        raise InputError(f"a sphere's centre needs 4 or more points, got {len(x)}")
    A = np.concatenate([2 * x, np.ones((len(x), 1))], axis=1)
    c = np.linalg.lstsq(A, np.einsum("mi,mi->m", x, x), rcond=None)[0][:3]
    for _ in range(iterations):
        w = x - c
        rho = np.linalg.norm(w, axis=1)
        u = w / np.maximum(rho, 1e-300)[:, None]
        step = np.linalg.lstsq(u, rho - radius, rcond=None)[0]  # d(radius - |x - c|)/dc = u^T
        c = c + step
        if np.linalg.norm(step) < 1e-13:
            break
    return c


def pivot_calibration(T: Array, feature_of_row: Array, n_features: int) -> tuple[Array, Array]:
    r"""The tool point and the pivots from rows on fixed points: :math:`R_j t - c_{k_j} = -p_j` (least squares).

    Args:
        T: ``(M, 4, 4)`` tool poses of the rows on points.
        feature_of_row: ``(M,)`` the point each row touches, ``0..n_features-1``.
        n_features: number of points.

    Returns:
        The tool point ``(3,)`` and the pivots ``(n_features, 3)`` [m].

    Raises:
        InputError: the orientations do not vary enough to tell the tool point.
    """
    M = len(T)
    A = np.zeros((3 * M, 3 + 3 * n_features))
    A[:, :3] = T[:, :3, :3].reshape(3 * M, 3)
    for j, k in enumerate(np.asarray(feature_of_row, dtype=int)):
        A[3 * j : 3 * j + 3, 3 + 3 * k : 6 + 3 * k] = -np.eye(3)
    found, _, rank, _ = np.linalg.lstsq(A, -T[:, :3, 3].reshape(-1), rcond=None)
    solution = np.array(found, dtype=np.float64)
    if rank < A.shape[1]:
        raise InputError(
            "pivot calibration: the tool orientations on each point do not vary enough to tell the tool point "
            "(touch each point from 3 or more clearly different orientations)"
        )
    return solution[:3], solution[3:].reshape(n_features, 3)


def spread(x: Array) -> Array:
    """RMS distance ``(...)`` of points ``(..., N, 3)`` from their centroid [m] (invariant under rigid motions)."""
    return np.sqrt(np.mean(np.sum((x - x.mean(axis=-2, keepdims=True)) ** 2, axis=-1), axis=-1))


def placeholder(kind: str) -> FeatureGeometry:
    """A feature's geometry before any fit (a kind's start replaces it): the origin, or the plane z = 0."""
    if kind == "plane":
        return FeatureGeometry("plane", normal=np.array([0.0, 0.0, 1.0]), offset=0.0)
    if kind == "pair":
        return FeatureGeometry("pair")
    return FeatureGeometry(kind, centre=np.zeros(3))
