r"""Simulated campaigns without readings: a touch probe on points, spheres and planes, and a ball bar.

The truth robot (e.g. :func:`~pincal.measurements.simulation.perturb_joint_placements`) carries a
tool point :math:`t`; the features stand in its workspace. For each row a point on the feature is
drawn, moved by the noise (the robot's repeatability and the probe's: a Gaussian vector, sigma
per axis), and the configuration that brings the truth's tool point there is found by damped
least squares on the position (3 of 6 joints' freedom) from a random configuration, so that the
orientations vary as the start's do (collisions are not simulated). The rows hold only those joint
values and the feature's label: what a probe campaign records. Every set says it is simulated.

Layouts (:func:`simulate_contacts`): ``"point"``, :data:`N_POINTS` fixed points; ``"sphere"``,
:data:`N_SPHERES` spheres of radius ``radius_m`` touched on their upper half; ``"plane"``, the three
visible faces of a datum cube of side :data:`CUBE_SIDE_M`; ``"pair"``, a ball bar of length
``length_m`` placed anew for every pair.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics import lie
from pincal.kinematics.error_model import Poe42, chain_jacobian
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.features import Feature
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import configurations_in_box

#: Fixed points of a ``"point"`` layout.
N_POINTS = 3
#: Spheres of a ``"sphere"`` layout.
N_SPHERES = 2
#: Side of the datum cube of a ``"plane"`` layout [m]; rows touch the middle 80 % of each face.
CUBE_SIDE_M = 0.3
#: Random configurations the solver starts from, and how many of the nearest it chooses among.
POOL, NEAREST = 2048, 16
#: The simulated tool point in the tool frame [m]: a 120 mm stylus, slightly off axis.
DEFAULT_TOOL_POINT = (0.004, -0.006, 0.12)


@dataclass(frozen=True, eq=False)
class SimulatedContacts:
    """A simulated campaign without readings, with the truth behind it.

    Attributes:
        measurements: the rows (``source`` starts with "simulated").
        truth: the robot that touched the features.
        tool_point: ``(3,)`` the true tool point in the tool frame [m].
        true_points: ``(N, 3)`` where the truth's tool point was at each row [m] (noise included).
        description: how the set was made, one line.
    """

    measurements: MeasurementSet
    truth: PoeModel
    tool_point: Array
    true_points: Array
    description: str


def reach(
    truth: PoeModel,
    tool_point: Array,
    targets: Array,
    start: Array,
    iterations: int = 100,
    damping: float = 1e-9,
    max_step_rad: float = 0.2,
) -> tuple[Array, np.ndarray]:
    r"""Joint values putting the truth's tool point on each target, by damped least squares from ``start``.

    :math:`\delta q = J^T (J J^T + \lambda I)^{-1} (x^* - x)` with :math:`J = [I, -[x]_\times]\,C`
    (:math:`C` the joints' spatial twists), steps clamped to ``max_step_rad``.

    Returns:
        ``(N, n)`` joint values and ``(N,)`` which converged (within 1e-10 m) inside the limits.
    """
    em = Poe42(truth)
    p = np.zeros(em.n_params)
    Q = np.array(start, dtype=float)
    for _ in range(iterations):
        T, _, C = chain_jacobian(em, p, Q)
        x = lie.act(T, np.broadcast_to(tool_point, (len(Q), 3)))
        error = targets - x
        if np.all(np.linalg.norm(error, axis=1) < 1e-12):
            break
        move = np.concatenate([np.broadcast_to(np.eye(3), (len(x), 3, 3)), -lie.hat3(x)], axis=2)
        Jx = move @ C
        A = Jx @ np.swapaxes(Jx, 1, 2) + damping * np.eye(3)
        step = np.einsum("nji,nj->ni", Jx, np.linalg.solve(A, error[..., None])[..., 0])
        largest = np.abs(step).max(axis=1, keepdims=True)
        Q += step * np.minimum(1.0, max_step_rad / np.maximum(largest, 1e-300))
    T = truth.forward(Q)
    x = lie.act(T, np.broadcast_to(tool_point, (len(Q), 3)))
    inside = np.all((Q >= truth.lower - 1e-9) & (Q <= truth.upper + 1e-9), axis=1)
    return Q, (np.linalg.norm(targets - x, axis=1) < 1e-10) & inside


def _reachable_points(truth: PoeModel, tool_point: Array, n: int, rng: np.random.Generator, box: object) -> Array:
    Q = configurations_in_box(truth, n, rng, box)  # type: ignore[arg-type]
    return lie.act(truth.forward(Q), np.broadcast_to(tool_point, (n, 3)))


def upper_directions(n: int, rng: np.random.Generator) -> Array:
    """``(n, 3)`` random unit vectors over a sphere's upper half (z > 0), where a probe from above can touch it."""
    u = rng.normal(size=(n, 3))
    u[:, 2] = np.abs(u[:, 2]) + 0.3  # away from the equator, which a stylus reaches only sideways
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _feature_points(
    kind: str, n: int, rng: np.random.Generator, anchors: Array, size: float
) -> tuple[Array, np.ndarray]:
    """``(n, 3)`` points on the features of a layout and ``(n,)`` the feature of each (anchors: reachable points)."""
    if kind == "point":
        which = np.arange(n) % len(anchors)
        return anchors[which], which
    if kind == "sphere":
        which = np.arange(n) % len(anchors)
        return anchors[which] + size * upper_directions(n, rng), which
    if kind == "plane":  # the top, front (-x) and side (-y) faces of a cube centred on the anchor
        which = np.arange(n) % 3
        half = CUBE_SIDE_M / 2
        local = rng.uniform(-0.8 * half, 0.8 * half, size=(n, 3))
        axis = np.array([2, 0, 1])[which]
        local[np.arange(n), axis] = np.where(axis == 2, half, -half)
        return anchors[0] + local, which
    raise InputError(f"unknown layout {kind!r}; choose point, sphere, plane or pair")


def simulate_contacts(
    nominal: PoeModel,
    truth: PoeModel,
    layouts: Sequence[str],
    n_rows: int = 120,
    seed: int = 0,
    noise_m: float = 1e-5,
    tool_point: ArrayLike = DEFAULT_TOOL_POINT,
    radius_m: float = 0.025,
    length_m: float = 0.3,
    workspace: tuple[ArrayLike, ArrayLike] | None = None,
    label: str = "",
) -> SimulatedContacts:
    """Simulate a campaign of rows without readings on the truth robot (module docstring).

    Args:
        nominal: the model a calibration starts from (its joint names).
        truth: the robot that touches the features.
        layouts: any of ``"point"``, ``"sphere"``, ``"plane"``, ``"pair"``; the rows are shared
            evenly between them (a pair counts two rows).
        n_rows: rows in all.
        seed: seed of every draw.
        noise_m: standard deviation per axis of where the tool point really was [m].
        tool_point: the true tool point in the tool frame [m].
        radius_m: the spheres' radius [m] (the tool point's distance from the centre).
        length_m: the ball bar's length [m].
        workspace: ``(lower, upper)`` box [m] for the features' anchors and the start
            configurations, or None.
        label: text added to the description.

    Raises:
        InputError: an unknown layout, or configurations that cannot be found.
    """
    if not layouts:
        raise InputError("simulate_contacts: give at least one layout (point, sphere, plane, pair)")
    rng = np.random.default_rng(seed)
    t = np.asarray(tool_point, dtype=float).reshape(3)
    share = n_rows // len(layouts)
    joints, labels, truths = [], [], []
    features: dict[str, Feature] = {}
    for kind in layouts:
        n = share - (share % 2 if kind == "pair" else 0)
        if kind == "pair":
            Q_a, x_a, Q_b, x_b = bar_placements(truth, t, n // 2, length_m, noise_m, rng, workspace)
            for i in range(n // 2):
                name = f"bar{i + 1}"
                features[name] = Feature("pair", length_m=length_m)
                joints += [Q_a[i], Q_b[i]]
                truths += [x_a[i], x_b[i]]
                labels += [name, name]
            continue
        n_anchors = {"point": N_POINTS, "sphere": N_SPHERES, "plane": 1}.get(kind, 1)
        anchors = _reachable_points(truth, t, n_anchors, rng, workspace)
        Q, x, which = _feature_rows(truth, t, kind, n, rng, anchors, radius_m, noise_m, workspace)
        names = [f"{kind}{k + 1}" for k in which]
        for name in set(names):
            features[name] = Feature(kind, radius_m=radius_m if kind == "sphere" else None)
        joints += list(Q)
        truths += list(x)
        labels += names
    parts = [
        f"simulated: {len(joints)} rows without readings ({', '.join(layouts)}) of {truth.tool_frame!r} in "
        f"{truth.base_frame!r}",
        f"tool point {np.round(t * 1e3, 3).tolist()} mm",
        f"noise sigma {noise_m * 1e3:g} mm per axis",
        f"seed {seed}",
    ]
    if "sphere" in layouts:
        parts.append(f"spheres of radius {radius_m * 1e3:g} mm")
    if "pair" in layouts:
        parts.append(f"ball bar {length_m * 1e3:g} mm")
    if label:
        parts.append(label)
    description = "; ".join(parts)
    mset = MeasurementSet.from_contacts(
        np.array(joints), labels, features, joint_names=nominal.joint_names, source=description
    )
    return SimulatedContacts(mset, truth, t, np.array(truths), description)


def _feature_rows(
    truth: PoeModel,
    t: Array,
    kind: str,
    n: int,
    rng: np.random.Generator,
    anchors: Array,
    size: float,
    noise: float,
    box: object,
) -> tuple[Array, Array, np.ndarray]:
    """``n`` rows on the features of a layout: configurations, tool points reached and features (points redrawn)."""
    Q, x, which = np.zeros((0, truth.n_joints)), np.zeros((0, 3)), np.zeros(0, dtype=int)
    for _ in range(5):
        missing = n - len(Q)
        if missing <= 0:
            return Q[:n], x[:n], which[:n]
        points, features = _feature_points(kind, 2 * missing if len(Q) else missing, rng, anchors, size)
        found, reached_points, reached = configurations_reaching(
            truth, t, points + rng.normal(scale=noise, size=points.shape), rng, box
        )
        Q = np.vstack([Q, found[reached]])
        x = np.vstack([x, reached_points[reached]])
        which = np.concatenate([which, features[reached]])
    if len(Q) < n:
        raise InputError(f"simulate_contacts: only {len(Q)} of the {n} {kind} rows could be reached")
    return Q[:n], x[:n], which[:n]


def configurations_reaching(
    truth: PoeModel,
    tool_point: Array,
    targets: Array,
    rng: np.random.Generator,
    box: object,
    tries: int = 10,
    joint_bounds: tuple[Array, Array] | None = None,
) -> tuple[Array, Array, np.ndarray]:
    """Configurations putting the tool point on ``(M, 3)`` targets [m], the points reached, and which did (indices).

    Each try starts the solver (:func:`reach`) at one of the :data:`NEAREST` random
    configurations (of a pool in the workspace box, inside ``joint_bounds`` if given) whose tool
    point is nearest the target: the orientations vary as the pool's do.
    """
    pool = configurations_in_box(truth, max(POOL, 4 * len(targets)), rng, box, joint_bounds)  # type: ignore[arg-type]
    pool_points = lie.act(truth.forward(pool), np.broadcast_to(tool_point, (len(pool), 3)))
    distance = np.linalg.norm(targets[:, None, :] - pool_points[None], axis=2)
    nearest = np.argsort(distance, axis=1)[:, :NEAREST]
    Q = np.empty((len(targets), truth.n_joints))
    todo = np.arange(len(targets))
    for _ in range(tries):
        start = pool[nearest[todo, rng.integers(NEAREST, size=len(todo))]]
        found, ok = reach(truth, tool_point, targets[todo], start)
        Q[todo[ok]] = found[ok]
        todo = todo[~ok]
        if not todo.size:
            break
    reached = np.setdiff1d(np.arange(len(targets)), todo)
    return Q, lie.act(truth.forward(Q), np.broadcast_to(tool_point, (len(Q), 3))), reached


def bar_placements(
    truth: PoeModel,
    t: Array,
    n: int,
    length: float,
    noise: float,
    rng: np.random.Generator,
    box: object,
    strict: bool = True,
) -> tuple[Array, Array, Array, Array]:
    """``n`` ball-bar placements: a random configuration at one end, the other ``length`` away in a random direction.

    The bar's ends are :math:`A = x_a - n_a` and :math:`B = A + L u`; the tool point at the second
    end is :math:`B + n_b` (both ends carry the noise). Placements whose second end the truth
    cannot reach are drawn again, 50 rounds at most.

    Returns:
        The first ends' configurations and tool points, the second ends' (``(P, n)``, ``(P, 3)``
        each; ``P = n`` unless not ``strict``).

    Raises:
        InputError: ``strict`` and fewer than ``n`` placements reached.
    """
    found: list[tuple[Array, Array, Array, Array]] = []
    for _ in range(50):
        k = n - len(found)
        if k == 0:
            break
        Q_a = configurations_in_box(truth, k, rng, box)  # type: ignore[arg-type]
        x_a = lie.act(truth.forward(Q_a), np.broadcast_to(t, (k, 3)))
        u = rng.normal(size=(k, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        target = x_a - rng.normal(scale=noise, size=(k, 3)) + length * u + rng.normal(scale=noise, size=(k, 3))
        Q_b, x_b, ok = configurations_reaching(truth, t, target, rng, box, tries=3)
        found += [(Q_a[i], x_a[i], Q_b[i], x_b[i]) for i in ok]
    if len(found) < n and strict:
        raise InputError(f"simulate_contacts: only {len(found)} of {n} ball-bar placements could be reached")
    if not found:
        return np.zeros((0, truth.n_joints)), np.zeros((0, 3)), np.zeros((0, truth.n_joints)), np.zeros((0, 3))
    Q_a, x_a, Q_b, x_b = (np.array(column) for column in zip(*found, strict=True))
    return Q_a, x_a, Q_b, x_b
