"""A touch probe's fitted quantities as a result holds them, and the kind rebuilt from them.

:func:`probe_state` is :meth:`TouchProbe.state <pincal.identification.kinds.probe.TouchProbe.state>`
(``report.json`` ``kind_state``): the tool point, every touched feature by label with its fitted
geometry in the base frame, and, for data without a length, the spread of the tool points that
normalises the residuals (:mod:`.probe`). :func:`probe_from_state` is its exact inverse
(:meth:`~pincal.identification.kinds.probe.TouchProbe.from_state`): the kind on given rows whose
zero nuisance vector holds that state, as ``pincal view DIR`` draws a result folder with it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import numpy as np

from pincal.exceptions import InputError
from pincal.identification.kinds.base import state_array
from pincal.identification.kinds.contact_geometry import FeatureGeometry
from pincal.identification.kinds.probe_index import ProbeKind
from pincal.kinematics.lie import Array
from pincal.measurements.sets import MeasurementSet

#: A touch probe's type (:class:`~pincal.identification.kinds.probe.TouchProbe`, which imports this module).
Probe = TypeVar("Probe", bound=ProbeKind)


def probe_state(kind: ProbeKind, nu: Array) -> dict[str, Any]:
    """``tool_points`` ``(1, 3)`` [m], ``target_labels`` (``("tool point",)``), ``features`` by label (SI).

    Each touched feature: ``kind``, ``n_rows``, its given ``radius_m`` or ``length_m`` and its
    fitted ``centre_m`` or ``normal`` and ``offset_m``; ``spread_m`` [m] as well when the
    residuals are normalised by the nominal model's spread of the tool points (no length).
    """
    t, geometry = kind.solution(nu)
    counts = np.bincount(np.asarray(kind.measurements.targets), minlength=len(kind.labels))
    features = {  # the labels these rows touch (a split's side may miss some of the file's)
        label: {"kind": f.kind, "n_rows": int(n), **_sizes(f), **geometry[label].to_dict()}
        for label, f, n in zip(kind.labels, kind.features, counts, strict=True)
        if n
    }
    out: dict[str, Any] = {"tool_points": t[None, :], "target_labels": ("tool point",), "features": features}
    if kind.spread0 is not None:
        out["spread_m"] = kind.spread0
    return out


def _sizes(feature: Any) -> dict[str, float]:
    """A feature's given ``radius_m`` or ``length_m``."""
    return {k: v for k, v in (("radius_m", feature.radius_m), ("length_m", feature.length_m)) if v is not None}


def probe_from_state(cls: Callable[..., Probe], measurements: MeasurementSet, state: Mapping[str, Any]) -> Probe:
    """The kind ``cls`` on ``measurements`` at a state's tool point and features (the inverse of :func:`probe_state`).

    Raises:
        InputError: the tool point or a touched feature missing, of another kind than the rows
            say, or of the wrong shape (``kind_state.features.<label>.<key>`` named).
    """
    t = state_array(state, "tool_points", (1, 3))[0]
    given = state.get("features")
    if not isinstance(given, Mapping):
        raise InputError("kind_state.features: missing (the fitted features by label)")
    touched = set(np.asarray(measurements.targets).tolist())
    geometry = {}
    for k, (label, feature) in enumerate(zip(measurements.target_labels, measurements.features, strict=True)):
        if k not in touched or feature.kind == "pair":
            continue
        entry = given.get(label)
        if not isinstance(entry, Mapping):
            raise InputError(f"kind_state.features.{label}: missing (the result holds no fit of this feature)")
        if entry.get("kind") != feature.kind:
            raise InputError(f"kind_state.features.{label}: a {entry.get('kind')}, the rows touch a {feature.kind}")
        geometry[label] = _geometry(label, feature.kind, entry)
    kind = cls(measurements, t, True, geometry)
    spread = state.get("spread_m")
    if spread is not None:
        kind.spread0 = float(state_array(state, "spread_m", ()))
    return kind


def _geometry(label: str, kind: str, entry: Mapping[str, Any]) -> FeatureGeometry:
    """A feature's geometry from its report entry (a centre, or a plane's unit normal and offset)."""
    if kind != "plane":
        return FeatureGeometry(kind, centre=_entry_array(label, entry, "centre_m", (3,)))
    normal = _entry_array(label, entry, "normal", (3,))
    length = float(np.linalg.norm(normal))
    if not length > 0:
        raise InputError(f"kind_state.features.{label}.normal: expected a non-zero vector")
    return FeatureGeometry(kind, normal=normal / length, offset=float(_entry_array(label, entry, "offset_m", ())))


def _entry_array(label: str, entry: Mapping[str, Any], key: str, shape: tuple[int, ...]) -> Array:
    """:func:`~.base.state_array` of a feature's entry, its errors naming ``kind_state.features.<label>.<key>``."""
    try:
        return state_array(entry, key, shape)
    except InputError as exc:
        raise InputError(str(exc).replace("kind_state.", f"kind_state.features.{label}.", 1)) from None
