"""The embedded default data: simulated, labelled, reproducible from the simulator."""

import numpy as np

from pincal.identification.metrics import evaluate
from pincal.measurements import read_measurements
from pincal.measurements.datasets import default_campaign, default_data_path, load_default, write_default_data


def test_embedded_csv_is_labelled_simulated():
    """The packaged CSV's first line says it is simulated; the set read from it says so too."""
    path = default_data_path()
    assert path.is_file()
    assert path.read_text().splitlines()[0].startswith("# simulated data, not real measurements")
    _, mset = load_default()
    assert mset.is_simulated and len(mset) == 160 and mset.has_orientation


def test_regenerated_campaign_equals_the_embedded_file(tmp_path):
    """Re-running the simulator reproduces the packaged file: same header, same numbers to 1e-12."""
    nominal, shipped = load_default()
    campaign = default_campaign(nominal)
    fresh = campaign.measurements
    np.testing.assert_allclose(shipped.joints, fresh.joints, atol=1e-12, rtol=0)
    np.testing.assert_allclose(shipped.positions, fresh.positions, atol=1e-12, rtol=0)
    np.testing.assert_allclose(shipped.rotations, fresh.rotations, atol=1e-12, rtol=0)
    write_default_data(tmp_path / "again.csv")
    again = read_measurements(tmp_path / "again.csv", nominal)
    np.testing.assert_allclose(again.positions, shipped.positions, atol=1e-12, rtol=0)
    header = [line for line in (tmp_path / "again.csv").read_text().splitlines() if line.startswith("#")]
    assert header == [line for line in default_data_path().read_text().splitlines() if line.startswith("#")]


def test_nominal_and_truth_errors_on_the_default_data():
    """Nominal model: ACPE near 0.6 mm, ACAE near 0.15 deg; truth model: the noise level (~0.016 mm)."""
    nominal, mset = load_default()
    before = evaluate(nominal, mset)
    assert 0.5 < before.acpe_mm < 0.7 and 0.12 < before.acae_deg < 0.18
    floor = evaluate(default_campaign(nominal).truth, mset)
    # 3-D Gaussian noise of 0.010 mm per axis has a mean norm of 0.010 * sqrt(8 / pi) = 0.016 mm.
    assert 0.013 < floor.acpe_mm < 0.019
    assert 0.0038 < floor.acae_deg < 0.0058
