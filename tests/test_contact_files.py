"""Rows without a reading: the MeasurementSet fields, the file format and its one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

from pincal.exceptions import InputError
from pincal.measurements import DataError, MeasurementSet, read_measurements, write_measurements
from pincal.measurements.features import Feature

HEADER = "q1[deg],q2[deg],q3[deg],q4[deg],q5[deg],q6[deg],target,feature,radius[mm],length[mm]"
ROWS = [
    "0,10,90,0,30,0,tip,point,,",
    "5,10,90,0,30,0,tip,point,,",
    "0,20,80,0,30,0,ball,sphere,12.5,",
    "0,20,80,10,30,0,ball,sphere,12.5,",
    "0,20,80,10,30,10,top,plane,,",
    "0,20,80,10,35,10,b1,pair,,150",
    "0,25,80,10,35,10,b1,pair,,150",
]


def write(tmp_path, rows, header=HEADER):
    """A contact file with a comment line, the header and the rows."""
    path = tmp_path / "contacts.csv"
    path.write_text("# probe campaign\n" + header + "\n" + "\n".join(rows) + "\n")
    return path


def test_contact_file_reads_features_without_readings(tmp_path, tx60):
    """A contact file gives positions None, one Feature per label (radius, length in m) and the rows' lines."""
    mset = read_measurements(write(tmp_path, ROWS), tx60)
    assert mset.positions is None and not mset.has_readings and mset.rotations is None
    features = dict(zip(mset.target_labels, mset.features, strict=True))
    assert features == {
        "tip": Feature("point"),
        "ball": Feature("sphere", radius_m=0.0125),
        "top": Feature("plane"),
        "b1": Feature("pair", length_m=0.15),
    }
    assert [mset.target_labels[k] for k in mset.targets] == ["tip", "tip", "ball", "ball", "top", "b1", "b1"]
    np.testing.assert_array_equal(mset.rows, np.arange(3, 10))
    with pytest.raises(InputError, match="no measured points"):
        _ = mset.readings


def test_contact_file_round_trip(tmp_path, tx60):
    """write_measurements writes rows without a reading in the same columns, and they read back equal."""
    mset = read_measurements(write(tmp_path, ROWS), tx60)
    out = tmp_path / "again.csv"
    write_measurements(out, mset, joint_unit="deg", length_unit="mm", comment="simulated: a test")
    header = [line for line in out.read_text().splitlines() if not line.startswith("#")][0]
    assert header.endswith("target,feature,radius[mm],length[mm]") and "x" not in header.split(",")
    again = read_measurements(out, tx60)
    assert again.features == mset.features and again.target_labels == mset.target_labels
    np.testing.assert_allclose(again.joints, mset.joints, atol=1e-15)
    assert again.is_simulated


@pytest.mark.parametrize(
    ("rows", "header", "message"),
    [
        (ROWS[:5] + ROWS[6:], HEADER, r"line 8, column 'target': pair 'b1' has 1 row \(line 8\); a pair needs"),
        (ROWS + ["0,30,80,10,35,10,b1,pair,,150"], HEADER, r"line 10, column 'target': pair 'b1' has 3 rows"),
        (["0,20,80,0,30,0,ball,sphere,,"], HEADER, r"line 3, column 'radius\[mm\]': a sphere row needs its radius"),
        (["0,20,80,0,30,0,top,plane,12,"], HEADER, r"line 3, column 'radius\[mm\]': a plane takes no radius"),
        (ROWS[:2] + ["0,20,80,0,30,0,tip,plane,,"], HEADER, r"line 5, column 'feature': feature 'tip' is a point"),
        (ROWS[2:3] + ["1,20,80,0,30,0,ball,sphere,12.0,"], HEADER, r"line 4, column 'radius\[mm\]': sphere 'ball'"),
        (["0,20,80,0,30,0,ball,cube,,"], HEADER, r"line 3, column 'feature': 'cube': expected a feature kind"),
        (["0,20,80,0,30,0,b,pair,,150", "0,20,80,0,30,0,b,pair,,150"], HEADER, r"line 4: duplicate row"),
        (
            ["0,20,80,0,30,0,b,pair,,150", "0,20,80,0,30,0,b,pair,,151"],
            HEADER,
            r"line 4, column 'length\[mm\]': pair 'b': length 151 mm here, 150 mm on line 3",
        ),
        (["0,10,90,0,30,0,tip,sphere"], "q1[deg],q2[deg],q3[deg],q4[deg],q5[deg],q6[deg],target,feature", "no radius"),
        (["0,10,90,0,30,0,1,2,3,tip,point"], "q1,q2,q3,q4,q5,q6,x,y,z,target,feature", "readings .* and a feature"),
        (["0,10,90,0,30,0,tip,12"], "q1,q2,q3,q4,q5,q6,target,radius", "add a 'feature' column"),
        (["0,10,90,0,30,0,tip,point,2"], "q1,q2,q3,q4,q5,q6,target,feature,radius[deg]", "angle unit 'deg'"),
    ],
)
def test_contact_file_errors_name_file_line_and_column(tmp_path, tx60, rows, header, message):
    """Bad contact rows are DataErrors naming the file, the line and the column, in one line."""
    path = write(tmp_path, rows, header)
    with pytest.raises(DataError, match=message) as err:
        read_measurements(path, tx60)
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


def test_pair_rows_at_the_same_joints_and_weights(tmp_path, tx60):
    """A pair's two rows must be at different joints and carry one weight."""
    same = ["0,20,80,0,30,0,b,pair,,150,1", "0,20,80,0,30,0,b,pair,,150,2"]
    header = HEADER + ",weight"
    with pytest.raises(DataError, match="both rows at the same joint values"):
        read_measurements(write(tmp_path, same, header), tx60)
    weights = ["0,20,80,0,30,0,b,pair,,150,1", "0,21,80,0,30,0,b,pair,,150,2"]
    with pytest.raises(DataError, match=r"column 'weight': pair 'b': weights 1 \(line 3\) and 2"):
        read_measurements(write(tmp_path, weights, header), tx60)


def test_measurement_set_fields_of_rows_without_a_reading():
    """Positions None needs features (one per label) and no rotations; features with positions are refused."""
    Q = np.zeros((2, 6))
    with pytest.raises(InputError, match="no positions and no features"):
        MeasurementSet(Q, None)
    with pytest.raises(InputError, match="features are for rows without a reading"):
        MeasurementSet(Q, np.zeros((2, 3)), features=(Feature("point"),))
    with pytest.raises(InputError, match="rotations without positions"):
        MeasurementSet(Q, None, np.broadcast_to(np.eye(3), (2, 3, 3)), features=(Feature("point"),))
    with pytest.raises(InputError, match="1 features for the 2 labels"):
        MeasurementSet(Q, None, targets=np.array(["a", "b"]), features=(Feature("point"),))
    with pytest.raises(InputError, match="not described"):
        MeasurementSet.from_contacts(Q, ["a", "b"], {"a": Feature("point")})
    with pytest.raises(InputError, match="a sphere needs a positive finite radius"):
        Feature("sphere")
    with pytest.raises(InputError, match="a plane takes no length"):
        Feature("plane", length_m=0.1)


def test_split_keeps_a_pair_together():
    """split() moves a ball-bar pair's two configurations to the same side; subsets keep the features."""
    Q = np.arange(12 * 6, dtype=float).reshape(12, 6) * 1e-3
    labels = [f"b{k // 2}" for k in range(8)] + ["p"] * 4
    features = {f"b{k}": Feature("pair", length_m=0.2) for k in range(4)} | {"p": Feature("point")}
    mset = MeasurementSet.from_contacts(Q, labels, features)
    assert mset.n_configurations == 12 and mset.n_split_units == 8
    for seed in range(5):
        ident, valid = mset.split(5, seed=seed)
        for side in (ident, valid):
            counts = np.bincount(side.targets, minlength=len(side.target_labels))
            pairs = [k for k, f in enumerate(side.features) if f.kind == "pair"]
            assert all(counts[k] in (0, 2) for k in pairs)
        assert ident.features == mset.features
