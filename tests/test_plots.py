"""Plots of a calibration: the files written, their units and the SIMULATED label."""

from __future__ import annotations

import pytest

import pincal.plots as plots
from pincal.datasets import load_default
from pincal.identification import calibrate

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
            }
        )
        return save(fig, path)

    monkeypatch.setattr(plots, "save_figure", keep)
    return captured


def test_write_result_plots_writes_every_figure(results, tmp_path, figures):
    """Per-pose errors and histograms per set, and the convergence figure, as PNG files."""
    written = plots.write_result_plots(results["igwo+lm"], tmp_path)
    names = [p.name for p in written]
    assert names == [
        "pose_errors_identification.png",
        "histograms_identification.png",
        "pose_errors_validation.png",
        "histograms_validation.png",
        "convergence.png",
    ]
    for path in written:
        assert path.read_bytes()[:8] == PNG_MAGIC
    assert len(figures) == 5
    for fig in figures:
        assert "SIMULATED" in fig["suptitle"] + " ".join(fig["titles"])
    pose = figures[2]
    assert pose["ylabels"] == ["position error [mm]", "attitude error [deg]"] and "validation set" in pose["titles"][0]
    assert figures[1]["xlabels"] == ["position error [mm]", "attitude error [deg]"]


def test_convergence_has_a_global_panel_and_an_lm_panel(results, tmp_path, figures):
    """IGWO+LM: the pack's best fitness [eq. 13] and the LM cost; LM alone: the LM panel only."""
    plots.plot_stage_convergence(results["igwo+lm"], tmp_path / "a.png")
    plots.plot_stage_convergence(results["lm"], tmp_path / "b.png")
    two, one = figures
    assert two["ylabels"] == ["best fitness, eq. 13 [mm-equivalent]", "least-squares cost [mm^2-equivalent]"]
    assert two["xlabels"] == ["iteration", "accepted LM step"]
    assert one["ylabels"] == ["least-squares cost [mm^2-equivalent]"]
    assert "Convergence of igwo+lm" in two["suptitle"] and "(SIMULATED data)" in two["suptitle"]


def test_without_validation_only_identification_plots(results, tmp_path):
    """A result without a validation set gets the identification figures and the convergence."""
    names = [p.name for p in plots.write_result_plots(results["lm"], tmp_path)]
    assert names == ["pose_errors_identification.png", "histograms_identification.png", "convergence.png"]
