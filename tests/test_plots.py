"""Plots of a calibration: the files written, their scales, units, legends and the SIMULATED label."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pincal.view.plots as plots
from pincal.identification import calibrate
from pincal.measurements.datasets import load_default

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def results():
    """The default data calibrated by IGWO+LM (with validation) and by LM alone (without)."""
    poe, data = load_default()
    identification, validation = data.split(110, seed=0)
    return {
        "igwo+lm": calibrate(poe, identification, validation=validation),
        "lm": calibrate(poe, identification, method="lm"),
    }


@pytest.fixture
def figures(monkeypatch):
    """Capture every figure instead of only writing it (the file is still written)."""
    captured = []
    save = plots.save_figure

    def keep(fig, path):
        captured.append(
            {
                "suptitle": fig._suptitle.get_text() if fig._suptitle is not None else "",
                "titles": [ax.get_title() for ax in fig.axes],
                "ylabels": [ax.get_ylabel() for ax in fig.axes],
                "xlabels": [ax.get_xlabel() for ax in fig.axes],
                "yscales": [ax.get_yscale() for ax in fig.axes],
                "xscales": [ax.get_xscale() for ax in fig.axes],
                "texts": [t.get_text() for ax in fig.axes for t in ax.texts],
                "axis_legends": [ax.get_legend() is not None for ax in fig.axes],
                "figure_legends": len(fig.legends),
                "bars": [[(c.get_label(), len(c)) for c in ax.containers] for ax in fig.axes],
                "collections": [len(ax.collections) for ax in fig.axes],
            }
        )
        return save(fig, path)

    monkeypatch.setattr(plots, "save_figure", keep)
    return captured


def test_write_result_plots_writes_every_figure(results, tmp_path, figures):
    """Per-pose errors and histograms per set, the workspace and the convergence figure, as PNG files."""
    written = plots.write_result_plots(results["igwo+lm"], tmp_path)
    names = [p.name for p in written]
    assert names == [
        "pose_errors_identification.png",
        "histograms_identification.png",
        "pose_errors_validation.png",
        "histograms_validation.png",
        "workspace_errors.png",
        "convergence.png",
    ]
    for path in written:
        assert path.read_bytes()[:8] == PNG_MAGIC
    assert len(figures) == 6
    for fig in figures:
        assert "SIMULATED" in fig["suptitle"] + " ".join(fig["titles"])
        assert "equivalent" not in " ".join(fig["ylabels"] + fig["xlabels"] + fig["titles"] + fig["texts"])


def test_pose_errors_read_on_log_axes_with_their_means(results, tmp_path, figures):
    """Both models on log axes, each model's mean drawn and written, the legend outside the axes."""
    result = results["igwo+lm"]
    plots.plot_pose_errors(result, tmp_path / "p.png")
    (fig,) = figures
    assert fig["ylabels"] == ["position error [mm], log scale", "attitude error [deg], log scale"]
    assert fig["yscales"] == ["log", "log"] and "validation set" in fig["titles"][0]
    assert fig["figure_legends"] == 1 and not any(fig["axis_legends"])
    means = [t for t in fig["texts"] if t.startswith("mean ")]
    assert len(means) == 4 and any(t.endswith(" mm") for t in means) and any(t.endswith(" deg") for t in means)
    before, after = plots._before_after(result, result.validation)
    assert f"mean {before[0].mean():.3g} mm" in means and f"mean {after[0].mean():.3g} mm" in means


def test_histograms_bin_each_model_on_its_own_range(results, tmp_path, figures):
    """Log x axes; each model has 15 bins between its own extremes, so the calibrated errors spread over many bins."""
    result = results["igwo+lm"]
    plots.plot_error_histograms(result, tmp_path / "h.png")
    (fig,) = figures
    assert fig["xscales"] == ["log", "log"]
    assert fig["xlabels"] == ["position error [mm], log scale", "attitude error [deg], log scale"]
    assert fig["figure_legends"] == 1 and not any(fig["axis_legends"])
    for containers in fig["bars"]:
        assert [n for _, n in containers] == [15, 15]
    _, after = plots._before_after(result, result.validation)
    counts, _ = np.histogram(after[0], bins=np.geomspace(after[0].min() / 1.05, after[0].max() * 1.05, 16))
    assert np.count_nonzero(counts) >= 8


def test_workspace_figure_plots_both_models_against_distance(results, tmp_path, figures):
    """Error [mm, log] against the tool's distance from {S} [m]: both models, identification and validation rows."""
    plots.plot_workspace_errors(results["igwo+lm"], tmp_path / "w.png")
    (fig,) = figures
    assert fig["xlabels"] == ["distance of the tool from the base frame {S} [m]"]
    assert fig["ylabels"] == ["position error [mm], log scale"] and fig["yscales"] == ["log"]
    assert fig["collections"] == [4] and fig["figure_legends"] == 1


def test_convergence_states_its_units_and_what_the_global_stage_found(results, tmp_path, figures):
    """LM cost per step on a log axis; the global stage's gain over its start, or a note that it found none."""
    result = results["igwo+lm"]
    plots.plot_stage_convergence(result, tmp_path / "a.png")
    plots.plot_stage_convergence(results["lm"], tmp_path / "b.png")
    improving = [
        dataclasses.replace(s, history=np.array([2.0, 1.5, 1.2, 1.2])) if s.history_kind == "fitness" else s
        for s in result.stages
    ]
    plots.plot_stage_convergence(dataclasses.replace(result, stages=tuple(improving)), tmp_path / "c.png")
    two, one, gained = figures
    flat = np.ptp(next(s.history for s in result.stages if s.history_kind == "fitness")) == 0
    if flat:  # the demo's pack, seeded by the LM probe, finds nothing better
        assert any("found no improvement over its start" in t for t in two["texts"])
    assert two["ylabels"][1] == "sum of squared residuals, log scale" and two["yscales"][1] == "log"
    assert "cost in mm², with 1 rad of attitude error counted as 10 mm" in two["titles"][1]
    assert one["ylabels"] == ["sum of squared residuals, log scale"] and one["xlabels"] == [
        "accepted Levenberg-Marquardt step"
    ]
    assert gained["ylabels"][0].startswith("improvement of the best eq. 13 fitness")
    assert "fitness in mm, with 1 rad of attitude error counted as 10 mm" in gained["titles"][0]
    assert "Convergence of igwo+lm" in two["suptitle"] and "(SIMULATED data)" in two["suptitle"]


def test_without_validation_only_identification_plots(results, tmp_path):
    """A result without a validation set gets the identification figures, the workspace and the convergence."""
    names = [p.name for p in plots.write_result_plots(results["lm"], tmp_path)]
    assert names == [
        "pose_errors_identification.png",
        "histograms_identification.png",
        "workspace_errors.png",
        "convergence.png",
    ]


@pytest.fixture(scope="module")
def hand_result():
    """A SIMULATED TX60 sensor-on-the-hand campaign (one target, 40 + 20 views), plain LM."""
    from conftest import cached_poe

    from pincal.measurements.hand_simulation import simulate_hand_campaign
    from pincal.measurements.simulation import random_truth

    poe = cached_poe("tx60")
    truth, _ = random_truth(poe, 0, angle_rad=3e-4, length_m=3e-4)
    mount = np.eye(4)
    mount[2, 3] = 0.12
    rows = simulate_hand_campaign(poe, truth, mount, n_poses=60, seed=1).measurements
    ident, valid = rows.subset(np.arange(40)), rows.subset(np.arange(40, 60))
    fast = dict(method="lm", error_model="revolute", prior=None, compliance=None)
    return calibrate(poe, ident, validation=valid, frame="hand", sensor_pose=mount, **fast)


def test_hand_result_plots_the_spread_per_target_as_the_report_counts_it(hand_result, tmp_path, monkeypatch):
    """feature_spread.png: per target and set, nominal and calibrated RMS distances equal the report's; per-row too."""
    import pincal.view.kind_plots as kind_plots

    captured = []
    save = kind_plots._save

    def keep(fig, path):
        left, right = fig.axes
        captured.append(
            {
                "bars": [(c.get_label(), [b.get_height() for b in c]) for c in left.containers],
                "points": [np.asarray(c.get_offsets())[:, 1] for c in right.collections],
                "title": fig._suptitle.get_text(),
                "yscales": [ax.get_yscale() for ax in fig.axes],
                "ylabels": [ax.get_ylabel() for ax in fig.axes],
            }
        )
        return save(fig, path)

    monkeypatch.setattr(kind_plots, "_save", keep)
    names = [p.name for p in kind_plots.write_kind_plots(hand_result, tmp_path)]  # (write_result_plots: the CLI's)
    assert names == ["feature_spread.png"] and (tmp_path / "feature_spread.png").read_bytes()[:8] == PNG_MAGIC
    (figure,) = captured
    r = hand_result
    heights = dict(figure["bars"])
    for label, stats in (
        ("nominal model, identification rows", r.identification_before),
        ("calibrated model, identification rows", r.identification_after),
        ("nominal model, validation rows", r.validation_before),
        ("calibrated model, validation rows", r.validation_after),
    ):
        np.testing.assert_allclose(heights[label], [stats.rms_mm], rtol=1e-9)
    nominal_rows = np.concatenate(figure["points"][:2])  # identification, then validation rows
    assert len(nominal_rows) == 60
    np.testing.assert_allclose(np.sqrt(np.mean(nominal_rows[:40] ** 2)), r.identification_before.rms_mm, rtol=1e-9)
    assert "SIMULATED" in figure["title"] and figure["yscales"] == ["log", "log"]
    assert all("[mm]" in label for label in figure["ylabels"])


def test_rows_of_a_fixed_frame_have_no_feature_plot(results, tmp_path):
    """Tracker or base-frame rows measure no fixed feature: no feature_spread.png."""
    from pincal.view.kind_plots import write_kind_plots

    assert write_kind_plots(results["lm"], tmp_path) == []
    assert not (tmp_path / "feature_spread.png").exists()
