r"""Rows without a reading: a touch probe or pointed tool on fixed points, spheres and planes, and ball-bar pairs.

Each row says that at its joints the tool point :math:`x_j = T_j t` (the tool point :math:`t` in
the tool frame, estimated) lay on the feature its ``target`` names
(:mod:`pincal.measurements.features`; geometry and fits in :mod:`.contact_geometry`). Residuals,
"what the feature says" minus "what the model predicts" [m]:

.. math:: r_j = c - x_j\ \text{(point, 3)},\qquad r_j = \rho - |x_j - c|\ \text{(sphere)},\qquad
          r_j = d - n\cdot x_j\ \text{(plane)},\qquad r_{ab} = L - |x_a - x_b|\ \text{(pair)},

and the error vector of an item (what the metrics report) is :math:`r_j` itself for a point,
:math:`r_j u` with :math:`u = (x - c)/|x - c|` for a sphere, :math:`r_j n` for a plane and
:math:`r_{ab} u_{ab}` with :math:`u_{ab} = (x_a - x_b)/|x_a - x_b|` for a pair: the vector that
brings the predicted point onto the feature.

Derivatives, for a spatial twist :math:`\xi = (v, \omega)` of :math:`T_j`:
:math:`\delta x_j = v + \omega\times x_j = [I,\ -[x_j]_\times]\,\xi`, and
:math:`\partial x_j/\partial t = R_j`. With :math:`g = \partial r/\partial x` (:math:`-I` for a
point, :math:`-u^T` for a sphere, :math:`-n^T` for a plane; :math:`-u_{ab}^T` and :math:`+u_{ab}^T`
for a pair's two rows): :math:`\partial r/\partial\xi = g\,[I,\ -[x]_\times]`,
:math:`\partial r/\partial t = g R`; for the feature, :math:`\partial r/\partial c = I` (point),
:math:`u^T` (sphere), and for a plane :math:`\partial r/\partial d = 1`,
:math:`\partial r/\partial(a, b) = -x^T P [u_1\ u_2]/|m|` (:mod:`.contact_geometry`).

Gauge: every feature is unknown, so a move of the base frame is absorbed by them
(:meth:`TouchProbe.rebase`, ``fixes_base = False``); points and planes hold no length, so a
uniform scale of the robot, the tool point and the features keeps every residual's ratio
(:meth:`TouchProbe.rescale`): only a sphere's radius or a pair's length fixes the scale
(:mod:`pincal.identification.gauge` finds both numerically).

Worse than a free scale, such data have a degenerate fit: a robot whose joint axes all meet at
its tool point keeps the tool point still, on every pivot and every plane's common corner at
once, with zero residual; shrinking toward it lowers the cost as :math:`s^2`, and least squares
slides there from any start. So without a length the residuals are normalised by the spread of
the predicted tool points, :math:`\tilde r = r\,S_0/S` with
:math:`S^2 = \tfrac1N \sum_j |x_j - \bar x|^2` and :math:`S_0` its value on the nominal
model: homogeneous of degree 0, the scale becomes an exact gauge and the collapse gains nothing.
Its derivative adds :math:`-\tilde r\,dS/S` with
:math:`dS = \tfrac{1}{N S}\sum_j (x_j - \bar x)^T ([I, -[x_j]_\times]\,\xi_j + R_j\,dt)`
(a rank-one coupling of every row: :attr:`~.base.Linearisation.coupling`). The error vectors are
the physical ones (unnormalised; :math:`S_0/S` is 1 within the model's scale change).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.kinds.base import (
    CandidateRows,
    ChainTerm,
    KindLayout,
    Linearisation,
    MeasurementKind,
    ResidualBlock,
)
from pincal.identification.kinds.contact_geometry import (
    FeatureGeometry,
    chart_of_plane,
    orthonormal_basis,
    placeholder,
    spread,
)
from pincal.identification.kinds.drawing import Drawing
from pincal.identification.kinds.probe_candidates import contact_rows, plan_contacts
from pincal.identification.kinds.probe_drawing import probe_drawing
from pincal.identification.kinds.probe_index import probe_index
from pincal.identification.kinds.probe_start import fit_unseen, start_geometry
from pincal.identification.kinds.probe_state import probe_from_state, probe_state
from pincal.identification.kinds.tool_point import ToolPointRows
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet


class TouchProbe(MeasurementKind):
    """A tool point touching labelled features (points, spheres, planes) and ball-bar pairs (module docstring).

    Args:
        measurements: rows without a reading (``measurements.features``).
        tool_points: the tool point in the tool frame [m], ``(3,)`` or ``(1, 3)`` (the start value
            when estimated); default a closed-form estimate (:meth:`started`).
        estimate_points: estimate the tool point (default); False holds it at ``tool_points``.
        start: the features' start geometry by label (:meth:`started` computes it), or None.
        nominal: the nominal model, whose spread of the tool points normalises the residuals of
            data without a length (module docstring); None: no normalisation.
        whole_pairs: every pair must have both rows here (an error otherwise); False leaves out
            a pair with one (:meth:`with_measurements`: the pipeline's samples of configurations).
    """

    name = "probe"
    fixes_base = False

    @classmethod
    def options(cls) -> tuple[str, ...]:
        """``tool_points`` and ``estimate_points``."""
        return ("tool_points", "estimate_points")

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
        super().__init__(measurements)
        self._whole_pairs = whole_pairs
        if measurements.has_readings:
            raise InputError(
                f"{measurements.source}: frame {self.name!r} takes rows without a reading (a feature column); "
                "these rows hold readings: use frame 'base' or 'tracker'"
            )
        self._points_given = tool_points is not None
        t = np.zeros(3) if tool_points is None else np.asarray(tool_points, dtype=float).reshape(-1)
        if t.shape != (3,):
            raise InputError(f"tool_points: expected one tool point (3 numbers [m]), got {t.size} numbers")
        self.tool_point0 = t
        self.estimate_points = bool(estimate_points)
        self.labels = measurements.target_labels
        self.features = measurements.features
        self.fixes_scale = any(f.fixes_scale for f in self.features)
        self.start = start
        given = start or {}
        self._lay_out({label: given.get(label, placeholder(f.kind)) for label, f in self._features()})
        self.nominal = nominal
        #: The nominal model's spread of the tool points [m] (data without a length), or None.
        self.spread0: float | None = None
        if nominal is not None and not self.fixes_scale and len(measurements) > 1:
            self.spread0 = float(spread(lie.act(nominal.forward(measurements.joints), t)))

    def _features(self) -> list[tuple[str, Any]]:
        return list(zip(self.labels, self.features, strict=True))

    # ------------------------------------------------------------------ layout
    def _lay_out(self, geometry: dict[str, FeatureGeometry]) -> None:
        """Parameter columns, start values and the rows of each item block."""
        names = [f"tool.d{a} [m]" for a in "xyz"] if self.estimate_points else []
        centre_labels, plane_labels, centre_cols, plane_cols = [], [], [], []
        for label, feature in self._features():
            if feature.kind in ("point", "sphere"):
                centre_labels.append(label)
                centre_cols.append(np.arange(len(names), len(names) + 3))
                names += [f"feature_{label}.d{a} [m]" for a in "xyz"]
            elif feature.kind == "plane":
                plane_labels.append(label)
                plane_cols.append(np.arange(len(names), len(names) + 3))
                names += [f"feature_{label}.tilt{a} [rad]" for a in "12"] + [f"feature_{label}.doffset [m]"]
        self._names = tuple(names)
        self._centre_cols = np.array(centre_cols, dtype=int).reshape(-1, 3)
        self._plane_cols = np.array(plane_cols, dtype=int).reshape(-1, 3)
        self._c0 = np.array([geometry[k].centre for k in centre_labels], dtype=float).reshape(-1, 3)
        self._n0 = np.array([geometry[k].normal for k in plane_labels], dtype=float).reshape(-1, 3)
        self._d0 = np.array([geometry[k].offset for k in plane_labels], dtype=float)
        self._U = np.array([orthonormal_basis(n) for n in self._n0]).reshape(-1, 3, 2)
        self.index = probe_index(self.measurements, centre_labels, plane_labels, self._whole_pairs)
        self._layout = self._make_layout()

    def _make_layout(self) -> KindLayout:
        ix = self.index
        point, single = ix.rows["point"], np.r_[ix.rows["sphere"], ix.rows["plane"]]
        sizes = np.r_[np.full(len(point), 3), np.ones(len(single) + len(ix.pairs), dtype=int)]
        singles = np.r_[point, single]
        width = 2 if len(ix.pairs) else 1
        item_rows = np.concatenate([np.repeat(singles[:, None], width, axis=1), ix.pairs.reshape(-1, width)])
        w = np.asarray(self.measurements.weights)
        weights = np.r_[w[singles], w[ix.pairs].mean(axis=1) if len(ix.pairs) else np.zeros(0)]
        return KindLayout(
            item_offsets=np.r_[0, np.cumsum(sizes)].astype(int),
            item_rows=item_rows.astype(int),
            component_angles=np.zeros(int(sizes.sum()), dtype=bool),
            item_weights=weights,
        )

    @property
    def param_names(self) -> tuple[str, ...]:
        """``tool.d<axis> [m]``, then per feature its centre's ``feature_<label>.d<axis> [m]`` or a plane's 3."""
        return self._names

    @property
    def param_units(self) -> tuple[str, ...]:
        """``"m"``, or ``"rad"`` for a plane's tilts."""
        return tuple("rad" if n.endswith("[rad]") else "m" for n in self._names)

    @property
    def layout(self) -> KindLayout:
        """Items: point rows (3 components), then sphere and plane rows (1), then pairs (1; two rows each)."""
        return self._layout

    # ------------------------------------------------------------------ the nuisance quantities
    def geometry(self, nu: Array) -> tuple[Array, Array, Array, Array, Array]:
        """Tool point ``(..., 3)``, centres ``(..., Kc, 3)``, normals ``(..., Kp, 3)``, offsets, ``|m|``."""
        t = self.tool_point0 + (nu[..., :3] if self.estimate_points else 0.0)
        c = self._c0 + nu[..., self._centre_cols]
        m = self._n0 + np.einsum("kij,...kj->...ki", self._U, nu[..., self._plane_cols[:, :2]])
        norm = np.linalg.norm(m, axis=-1)
        return t, c, m / norm[..., None], self._d0 + nu[..., self._plane_cols[:, 2]], norm

    def solution(self, nu: ArrayLike) -> tuple[Array, dict[str, FeatureGeometry]]:
        """The tool point ``(3,)`` [m] and every feature's absolute geometry (one parameter vector)."""
        t, c, n, d, _ = self.geometry(np.asarray(nu, dtype=float))
        geometry = {label: self._placeholder_or_start(label) for label in self.labels}
        for label, i in self.index.centre_of.items():
            geometry[label] = FeatureGeometry(self.features[self.labels.index(label)].kind, centre=c[i].copy())
        for label, i in self.index.plane_of.items():
            geometry[label] = FeatureGeometry("plane", normal=n[i].copy(), offset=float(d[i]))
        return np.array(t), geometry

    def parameters_of(self, tool_point: Array, geometry: dict[str, FeatureGeometry]) -> Array:
        """The parameter vector of a tool point and absolute feature geometry (the inverse of :meth:`solution`)."""
        nu = np.zeros(self.n_params)
        if self.estimate_points:
            nu[:3] = np.asarray(tool_point, dtype=float) - self.tool_point0
        for label, i in self.index.centre_of.items():
            nu[self._centre_cols[i]] = geometry[label].centre - self._c0[i]
        for label, i in self.index.plane_of.items():
            start = FeatureGeometry("plane", normal=self._n0[i], offset=float(self._d0[i]))
            g = geometry[label]
            nu[self._plane_cols[i]] = chart_of_plane(start, g.normal, g.offset)  # type: ignore[arg-type]
        return nu

    def _placeholder_or_start(self, label: str) -> FeatureGeometry:
        return (self.start or {}).get(label) or placeholder(self.features[self.labels.index(label)].kind)

    # ------------------------------------------------------------------ residuals
    def _parts(self, T: Array, nu: Array, normalise: bool = True) -> tuple[list[Array], list[Array]]:
        """Residual components (normalised, unless told) and error vectors, block by block (batched)."""
        nu = np.asarray(nu, dtype=float)
        t, c, n, d, _ = self.geometry(nu)
        x = np.einsum("...nij,...j->...ni", T[..., :3, :3], t) + T[..., :3, 3]
        ix = self.index
        rp, rs, rl, rb = ix.rows["point"], ix.rows["sphere"], ix.rows["plane"], ix.pairs
        r_point = c[..., self.index.point_centre, :] - x[..., rp, :]
        w = x[..., rs, :] - c[..., self.index.sphere_centre, :]
        rho = np.linalg.norm(w, axis=-1)
        r_sphere = self.index.radius - rho
        normals = n[..., self.index.plane, :]
        r_plane = d[..., self.index.plane] - np.einsum("...mi,...mi->...m", normals, x[..., rl, :])
        wb = x[..., rb[:, 0], :] - x[..., rb[:, 1], :]
        length = np.linalg.norm(wb, axis=-1)
        r_pair = self.index.length - length
        residuals = [r_point.reshape(r_point.shape[:-2] + (-1,)), r_sphere, r_plane, r_pair]
        if self.spread0 is not None and normalise:
            factor = (self.spread0 / spread(x))[..., None]
            residuals = [factor * r for r in residuals]
        errors = [
            r_point,
            r_sphere[..., None] * w / rho[..., None],
            r_plane[..., None] * normals,
            r_pair[..., None] * wb / length[..., None],
        ]
        return residuals, errors

    def residuals(self, T: Array, nu: Array) -> Array:
        """``(..., R)``: point rows' 3 components, then the sphere, plane and pair residuals [m]."""
        return np.concatenate(self._parts(T, nu)[0], axis=-1)

    def errors(self, T: Array, nu: Array) -> tuple[Array, Array | None]:
        """``(..., M, 3)``: the vector that brings each item's predicted point onto its feature [m]; no attitude."""
        return np.concatenate(self._parts(T, nu)[1], axis=-2), None

    def evaluate(self, T: Array, nu: Array) -> tuple[Array, Array, Array | None]:
        """Residuals and errors from one prediction."""
        residuals, errors = self._parts(T, nu)
        return np.concatenate(residuals, axis=-1), np.concatenate(errors, axis=-2), None

    def linearise(self, T: Array, nu: Array) -> Linearisation:
        """Residuals and derivatives (module docstring)."""
        nu = np.asarray(nu, dtype=float)
        t, c, n, _, norm = self.geometry(nu)
        R = T[:, :3, :3]
        x = R @ t + T[:, :3, 3]
        move = np.concatenate([np.broadcast_to(np.eye(3), (len(x), 3, 3)), -lie.hat3(x)], axis=2)  # [I, -[x]]
        ix = self.index
        rp, rs, rl, rb = ix.rows["point"], ix.rows["sphere"], ix.rows["plane"], ix.pairs
        u_s = x[rs] - c[self.index.sphere_centre]
        u_s /= np.linalg.norm(u_s, axis=1, keepdims=True)
        n_l = n[self.index.plane]
        u_b = x[rb[:, 0]] - x[rb[:, 1]]
        u_b /= np.linalg.norm(u_b, axis=1, keepdims=True)
        # g = dr/dx per item, (M, d, 3)
        g_point = np.broadcast_to(-np.eye(3), (len(rp), 3, 3))
        g_single = -np.concatenate([u_s, n_l])[:, None, :]
        g_pair = -u_b[:, None, :]
        single = np.r_[rs, rl]
        n_p, n_1 = 3 * len(rp), len(single)
        raw = np.concatenate(self._parts(T, nu, normalise=False)[0])
        k, coupling = 1.0, None
        if self.spread0 is not None:  # the normalisation (module docstring)
            S = float(spread(x))
            k = self.spread0 / S
            centred = (x - x.mean(axis=0)) / (len(x) * S)
            coupling = (-(k / S) * raw, np.einsum("ni,nij->nj", centred, move))
            g_point, g_single, g_pair = k * g_point, k * g_single, k * g_pair
        blocks = []
        if len(rp):
            blocks.append(ResidualBlock(0, len(rp), 3, (ChainTerm(rp, g_point @ move[rp]),)))
        if n_1:
            blocks.append(ResidualBlock(n_p, n_1, 1, (ChainTerm(single, g_single @ move[single]),)))
        if len(rb):
            a, b = rb[:, 0], rb[:, 1]
            terms = (ChainTerm(a, g_pair @ move[a]), ChainTerm(b, -g_pair @ move[b]))
            blocks.append(ResidualBlock(n_p + n_1, len(rb), 1, terms))
        J = np.zeros((self._layout.n_components, self.n_params))
        if self.estimate_points:
            J[:n_p, :3] = (g_point @ R[rp]).reshape(-1, 3)
            J[n_p : n_p + n_1, :3] = (g_single @ R[single])[:, 0]
            J[n_p + n_1 :, :3] = (g_pair @ (R[rb[:, 0]] - R[rb[:, 1]]))[:, 0]
        for j, i in enumerate(self.index.point_centre):
            J[3 * j : 3 * j + 3, self._centre_cols[i]] = np.eye(3)
        for j, i in enumerate(self.index.sphere_centre):
            J[n_p + j, self._centre_cols[i]] = u_s[j]
        for j, i in enumerate(self.index.plane):
            P = np.eye(3) - np.outer(n[i], n[i])
            row = n_p + len(rs) + j
            J[row, self._plane_cols[i, :2]] = -(x[rl[j]] @ P @ self._U[i]) / norm[i]
            J[row, self._plane_cols[i, 2]] = 1.0
        if coupling is None:
            return Linearisation(raw, tuple(blocks), J)
        J[:, self._plane_cols.reshape(-1)] *= k
        J[:, self._centre_cols.reshape(-1)] *= k
        if self.estimate_points:
            J[:, :3] += np.outer(coupling[0], np.einsum("ni,nij->j", centred, R))
        return Linearisation(k * raw, tuple(blocks), J, coupling)

    # ------------------------------------------------------------------ start, gauge, state, drawing, planning
    def _copy(
        self, measurements: MeasurementSet, start: dict[str, FeatureGeometry] | None, whole_pairs: bool = True
    ) -> TouchProbe:
        kind = type(self)(
            measurements, self.tool_point0, self.estimate_points, start, self.nominal, whole_pairs=whole_pairs
        )
        kind._points_given = self._points_given
        return kind

    def with_measurements(self, measurements: MeasurementSet) -> TouchProbe:
        """The same tool point, feature starts and settings on other rows (their labels unchanged).

        A pair with one of its rows among them (a sample of configurations) is left out.
        """
        return self._copy(measurements, self.start, whole_pairs=False)

    def started(self, nominal: PoeModel) -> TouchProbe:
        """Closed-form starts on the nominal model: the tool point and the features (:mod:`.probe_start`)."""
        if self.start is not None:
            return self
        T = nominal.forward(self.measurements.joints)
        t, geometry = start_geometry(T, self.measurements, self.tool_point0 if self._points_given else None)
        kind = type(self)(self.measurements, t, self.estimate_points, geometry, nominal)
        kind._points_given = self._points_given
        return kind

    def rebase(self, nu: Array, X: Array) -> Array:
        r"""The features moved with the base (:math:`x \mapsto X x`); the tool point lives in the tool frame."""
        t, geometry = self.solution(nu)
        return self.parameters_of(t, {k: g.moved(np.asarray(X, dtype=float)) for k, g in geometry.items()})

    def rescale(self, nu: Array, s: float) -> Array:
        """The tool point and the features' lengths times ``s`` (radii and pair lengths are data, not scaled)."""
        t, geometry = self.solution(nu)
        return self.parameters_of(s * t, {k: g.scaled(s) for k, g in geometry.items()})

    def for_validation(self, measurements: MeasurementSet) -> TouchProbe:
        """The kind on validation rows; their features not seen here are fitted by :meth:`carry`.

        Raises:
            InputError: a label that names another feature than here, or a new feature with
                fewer rows than its closed-form fit needs.
        """
        mine = dict(self._features())
        for label, feature in zip(measurements.target_labels, measurements.features, strict=True):
            if label in mine and mine[label] != feature:
                raise InputError(
                    f"{measurements.source}: feature {label!r} is a {feature.describe()}, in the identification "
                    f"rows a {mine[label].describe()}"
                )
        start = self.start or {}
        geometry = {
            label: start.get(label, placeholder(f.kind))
            for label, f in zip(measurements.target_labels, measurements.features, strict=True)
        }
        return self._copy(measurements, geometry)

    def carry(self, nu: Array, T: Array, validation: MeasurementKind) -> Array:
        """The fitted tool point and features; a feature only the validation rows touch is fitted to them."""
        assert isinstance(validation, TouchProbe)
        t, geometry = self.solution(nu)
        x = lie.act(T, np.broadcast_to(t, (len(T), 3)))
        seen = {self.labels[k] for k in np.unique(np.asarray(self.measurements.targets)).tolist()}
        return validation.parameters_of(t, fit_unseen(validation.measurements, x, seen, geometry))

    def workspace(self, Q: Array) -> MeasurementKind:
        """The tool point at configurations ``Q`` (its predicted accuracy; :class:`ToolPointRows`)."""
        return ToolPointRows(self, Q)

    def state(self, nu: Array) -> dict[str, Any]:
        """``tool_points`` ``(1, 3)`` [m], ``target_labels``, ``features`` by label (:mod:`.probe_state`)."""
        return probe_state(self, nu)

    def describe(self) -> str:
        """What the rows touch."""
        counts = Counter(feature.kind for feature in self.features)
        shown = ", ".join(f"{n} {kind}{'s' if n > 1 else ''}" for kind, n in counts.items())
        return f"a tool point touching fixed features ({shown}), no readings"

    @classmethod
    def from_state(cls, measurements: MeasurementSet, state: Mapping[str, Any]) -> TouchProbe:
        """The kind started at the state's tool point and features (:func:`.probe_state.probe_from_state`)."""
        return probe_from_state(cls, measurements, state)

    def drawing(self, T: Array, nu: Array) -> Drawing:
        """The fitted features; per item the predicted tool point against its place (:mod:`.probe_drawing`)."""
        return probe_drawing(self, T, nu)

    @classmethod
    def candidate_options(cls) -> tuple[str, ...]:
        """``features``, ``tool_points``, ``length_m``, ``tolerance_m`` (:mod:`.probe_candidates`)."""
        return ("features", "tool_points", "length_m", "tolerance_m")

    @classmethod
    def candidate_rows(cls, nominal: PoeModel, Q: Array, **options: Any) -> CandidateRows:
        """A row per candidate and feature it touches, a pair per two consecutive ends (:mod:`.probe_candidates`)."""
        return contact_rows(cls, nominal, Q, **cls.candidate_settings(**options))

    @classmethod
    def candidate_configurations(
        cls,
        nominal: PoeModel,
        n: int,
        rng: np.random.Generator,
        workspace: tuple[Array, Array] | None = None,
        joint_bounds: tuple[Array, Array] | None = None,
        **options: Any,
    ) -> Array:
        """Configurations touching each feature in turn, then the bar's placements (:mod:`.probe_candidates`)."""
        return plan_contacts(nominal, n, rng, workspace, joint_bounds, **cls.candidate_settings(**options))
