"""Observability indices O1..O5 (method.md section 10)."""

import numpy as np
import pytest

from pincal import lie
from pincal.exceptions import InputError
from pincal.identification.kinds import BaseFrame
from pincal.identification.observability import (
    indices_from_singular_values,
    observability,
    observability_of_jacobian,
    scaled_jacobian,
)
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.error_model import Poe42, RevoluteErrors
from pincal.measurements import MeasurementSet


def test_indices_from_known_singular_values():
    """O1..O5 follow their definitions for s = (4, 2, 1) over m = 4 poses."""
    o = indices_from_singular_values([1.0, 4.0, 2.0], n_poses=4, scaling="none")
    assert o.O1 == pytest.approx(2.0 / 2.0)  # (4*2*1)^(1/3) / sqrt(4)
    assert o.O2 == pytest.approx(0.25)
    assert o.O3 == pytest.approx(1.0)
    assert o.O4 == pytest.approx(0.25)
    assert o.O5 == pytest.approx(1 / (0.25 + 0.5 + 1.0))
    assert o.rank == 3 and list(o.singular_values) == [4.0, 2.0, 1.0]


def test_rank_deficient_set_reports_zero_indices(tx60):
    """Position-only data: an offset reflector loses the 3 tool rotations (rank 39 of 42), O1, O3, O5 = 0.

    A reflector on joint 6's axis (the flange origin) also hides joint 6's rotation part: rank 36.
    """
    rng = np.random.default_rng(0)
    Q = tx60.random_configurations(40, rng)
    T = tx60.forward(Q)
    offset = np.array([[0.03, 0.0, 0.05]])
    mset = MeasurementSet(Q, lie.act(T, offset[0]))
    o = observability(CalibrationProblem(Poe42(tx60), BaseFrame(mset, tool_points=offset)))
    assert o.rank == 39
    assert o.O1 == 0 and o.O3 == 0 and o.O5 == 0
    on_axis = observability(CalibrationProblem(Poe42(tx60), MeasurementSet(Q, T[:, :3, 3])))
    assert on_axis.rank == 36


def test_unit_scaling_ignores_parameter_units(tx60):
    """With 'unit' scaling, rescaling a parameter's unit (a Jacobian column) leaves O1..O5 unchanged; 'none' not."""
    rng = np.random.default_rng(1)
    Q = tx60.random_configurations(50, rng)
    T = tx60.forward(Q)
    mset = MeasurementSet(Q, T[:, :3, 3], T[:, :3, :3])
    problem = CalibrationProblem(RevoluteErrors(tx60), mset)
    J = scaled_jacobian(problem, scaling="none")
    np.testing.assert_allclose(np.linalg.norm(scaled_jacobian(problem), axis=0), 1.0)
    units = 10.0 ** rng.uniform(-3, 3, J.shape[1])  # e.g. mm instead of m, mrad instead of rad
    for name in ("O1", "O2", "O3", "O4", "O5"):
        a = getattr(observability_of_jacobian(J, 50), name)
        b = getattr(observability_of_jacobian(J * units, 50), name)
        assert b == pytest.approx(a, rel=1e-9), name
        assert getattr(observability_of_jacobian(J * units, 50, "none"), name) != pytest.approx(
            getattr(observability_of_jacobian(J, 50, "none"), name), rel=1e-3
        )
    unit, none = observability(problem), observability(problem, scaling="none")
    assert unit.scaling == "unit" and none.scaling == "none" and unit.rank == none.rank == 30
    assert unit.O1 == pytest.approx(observability_of_jacobian(J, 50).O1, rel=1e-12)
    with pytest.raises(InputError, match="unit, none"):
        observability(problem, scaling="max")


def test_more_spread_poses_observe_better(tx60):
    """Poses spread over the joint ranges observe better (O1, O3) than poses clustered near zero."""
    rng = np.random.default_rng(2)
    wide = tx60.random_configurations(60, rng)
    narrow = wide * 0.05

    def indices(Q):
        T = tx60.forward(Q)
        return observability(CalibrationProblem(RevoluteErrors(tx60), MeasurementSet(Q, T[:, :3, 3], T[:, :3, :3])))

    assert indices(wide).O1 > indices(narrow).O1
    assert indices(wide).O3 > indices(narrow).O3
