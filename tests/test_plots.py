"""Plots of a calibration: the files written, their scales, units, legends and the SIMULATED label."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
from matplotlib.lines import Line2D
from matplotlib.patches import StepPatch

import pincal.view.plots as plots
from pincal.exceptions import InputError
from pincal.identification import calibrate
from pincal.measurements.datasets import load_default
from pincal.view.processes import PLOT_PROCESSES_VARIABLE, DrawingError, can_fork, draw_in_processes, plot_processes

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
    """Capture every figure instead of only writing it (the file is still written; drawn in this process)."""
    monkeypatch.setenv(PLOT_PROCESSES_VARIABLE, "1")  # a forked drawing process would capture in its own memory
    captured = []
    save = plots.save_figure

    def keep(fig, path):
        written = save(fig, path)  # drawn once: the tick labels are those of the file
        shown = [ax for ax in fig.axes if ax.axison]
        captured.append(
            {
                "suptitle": fig._suptitle.get_text() if fig._suptitle is not None else "",
                "titles": [ax.get_title() for ax in shown],
                "ylabels": [ax.get_ylabel() for ax in shown],
                "xlabels": [ax.get_xlabel() for ax in shown],
                "yscales": [ax.get_yscale() for ax in shown],
                "xscales": [ax.get_xscale() for ax in shown],
                "texts": [t.get_text() for ax in shown for t in ax.texts]
                + [t.get_text() for t in fig.texts if t is not fig._suptitle],
                "axis_legends": [ax.get_legend() is not None for ax in shown],
                "legend_labels": [t.get_text() for t in fig.texts if t is not fig._suptitle],
                "legend_samples": len([a for a in fig.artists if isinstance(a, Line2D)]),
                "figure_legends": len(fig.legends),  # matplotlib's own, which measures its labels
                "bars": [[(c.get_label(), len(c)) for c in ax.containers] for ax in shown],
                "stairs": [[len(s.get_data().values) for s in ax.patches if isinstance(s, StepPatch)] for ax in shown],
                "collections": [len(ax.collections) for ax in shown],
                "ticks": [
                    [t.get_text() for t in axis.get_majorticklabels() if t.get_visible()]
                    for ax in shown
                    for axis in (ax.xaxis, ax.yaxis)
                    if axis.get_tick_params()["labelbottom" if axis is ax.xaxis else "labelleft"]
                ],
                "layout_engine": fig.get_layout_engine(),
            }
        )
        return written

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


def test_figures_lay_out_without_measuring_and_label_every_tick_once(results, tmp_path, figures):
    """No layout engine, no math text; on every axis the tick labels are distinct plain numbers."""
    plots.write_result_plots(results["igwo+lm"], tmp_path)
    plots.write_result_plots(results["lm"], tmp_path)
    assert len(figures) == 10
    for fig in figures:
        assert fig["layout_engine"] is None
        for labels in fig["ticks"]:
            assert len(labels) >= 2 and len(set(labels)) == len(labels), labels
            assert all(float(label.replace("\N{MINUS SIGN}", "-")) is not None for label in labels)  # no "$10^{-2}$"


def test_pose_errors_read_on_log_axes_with_their_means(results, tmp_path, figures):
    """Both models on log axes, each model's mean drawn and written, the legend outside the axes."""
    result = results["igwo+lm"]
    plots.plot_pose_errors(result, tmp_path / "p.png")
    (fig,) = figures
    assert fig["ylabels"] == ["position error [mm], log scale", "attitude error [deg], log scale"]
    assert fig["yscales"] == ["log", "log"] and "validation set" in fig["titles"][0]
    assert fig["legend_samples"] == 2 and fig["figure_legends"] == 0 and not any(fig["axis_legends"])
    means = [t for t in fig["texts"] if t.startswith("mean ")]
    assert len(means) == 4 and any(t.endswith(" mm") for t in means) and any(t.endswith(" deg") for t in means)
    before, after = result.validation_before, result.validation_after  # the report's figures, not the plot's helper
    for stats in (before, after):
        assert f"mean {stats.acpe_mm:.3g} mm" in means and f"mean {stats.acae_deg:.3g} deg" in means
    assert fig["xlabels"][-1] == "row of the validation set (1 to 50, in file order)"  # not the file's rows
    assert result.chosen == "lm-probe"  # the demo's pack keeps the probe: the legend names it
    assert "calibrated model (igwo+lm: its lm-probe estimate)" in fig["legend_labels"]


def test_histograms_bin_each_model_on_its_own_range(results, tmp_path, figures):
    """Log x axes; each model has 15 bins between its own extremes, so the calibrated errors spread over many bins."""
    result = results["igwo+lm"]
    plots.plot_error_histograms(result, tmp_path / "h.png")
    (fig,) = figures
    assert fig["xscales"] == ["log", "log"]
    assert fig["xlabels"] == ["position error [mm], log scale", "attitude error [deg], log scale"]
    assert fig["legend_samples"] == 2 and fig["figure_legends"] == 0 and not any(fig["axis_legends"])
    assert fig["stairs"] == [[15, 15], [15, 15]]  # one step patch of 15 bins per model and panel
    valid = result.validation  # the models' position errors [mm], computed here, not by the plot's helper
    after = np.linalg.norm(result.model.forward(valid.joints)[:, :3, 3] - valid.positions, axis=1) * 1e3
    before = np.linalg.norm(result.nominal.forward(valid.joints)[:, :3, 3] - valid.positions, axis=1) * 1e3
    assert np.mean(after) == pytest.approx(result.validation_after.acpe_mm, rel=1e-9)
    assert np.mean(before) == pytest.approx(result.validation_before.acpe_mm, rel=1e-9)
    counts, _ = np.histogram(after, bins=np.geomspace(after.min() / 1.05, after.max() * 1.05, 16))
    assert np.count_nonzero(counts) >= 8
    # the means are in the titles, above the bars, not written over them
    assert not any(t.startswith("mean") for t in fig["texts"])
    assert fig["titles"][0] == f"means (dashed): nominal {before.mean():.3g} mm, calibrated {after.mean():.3g} mm"


def test_workspace_figure_plots_both_models_against_distance(results, tmp_path, figures):
    """Error [mm, log] against the tool's distance from {S} [m]: both models, identification and validation rows."""
    plots.plot_workspace_errors(results["igwo+lm"], tmp_path / "w.png")
    (fig,) = figures
    assert fig["xlabels"] == ["distance of the tool from the base frame {S} [m]"]
    assert fig["ylabels"] == ["position error [mm], log scale"] and fig["yscales"] == ["log"]
    assert fig["collections"] == [4] and fig["legend_samples"] == 4 and fig["figure_legends"] == 0
    assert fig["legend_labels"][:2] == ["nominal model, identification rows", "nominal model, validation rows"]


def test_convergence_states_its_units_and_what_the_global_stage_found(results, tmp_path, figures):
    """LM cost per step (log over a decade, else its excess in %); the global stage's gain, or a line saying none."""
    result = results["igwo+lm"]
    plots.plot_stage_convergence(result, tmp_path / "a.png")
    from_nominal = [dataclasses.replace(s, history=np.array([40.0, 2.0, 0.03, 0.029])) for s in results["lm"].stages]
    plots.plot_stage_convergence(dataclasses.replace(results["lm"], stages=tuple(from_nominal)), tmp_path / "b.png")
    improving = [
        dataclasses.replace(s, history=np.array([2.0, 1.5, 1.2, 1.2])) if s.history_kind == "fitness" else s
        for s in result.stages
    ]
    plots.plot_stage_convergence(dataclasses.replace(result, stages=tuple(improving)), tmp_path / "c.png")
    seeded, one, gained = figures
    flat = np.ptp(next(s.history for s in result.stages if s.history_kind == "fitness")) == 0
    assert flat  # the demo's pack, seeded by the LM probe, finds nothing better: a line, not a panel
    assert len(seeded["titles"]) == 1 and any("igwo: no improvement over its start" in t for t in seeded["texts"])
    lowest = min(min(s.history) for s in result.stages if s.history_kind == "cost")
    assert seeded["yscales"] == ["linear"] and seeded["ylabels"] == [f"cost above the lowest ({lowest:.6g}) [%]"]
    assert "cost in mm², with 1 rad of attitude error counted as 10 mm" in seeded["titles"][0]
    assert one["ylabels"] == ["sum of squared residuals, log scale"] and one["yscales"] == ["log"]
    assert one["xlabels"] == ["accepted Levenberg-Marquardt step"] and one["texts"] == []  # no global stage
    assert gained["ylabels"][0].startswith("improvement of the best eq. 13 fitness")
    assert "fitness in mm, with 1 rad of attitude error counted as 10 mm" in gained["titles"][0]
    assert len(gained["titles"]) == 2 and not any("no improvement" in t for t in gained["texts"])
    assert "Convergence of igwo+lm" in seeded["suptitle"] and "(SIMULATED data)" in seeded["suptitle"]


def test_without_validation_only_identification_plots(results, tmp_path):
    """A result without a validation set gets the identification figures, the workspace and the convergence."""
    names = [p.name for p in plots.write_result_plots(results["lm"], tmp_path)]
    assert names == [
        "pose_errors_identification.png",
        "histograms_identification.png",
        "workspace_errors.png",
        "convergence.png",
    ]


def test_png_files_hold_the_drawn_pixels(results, tmp_path):
    """save_figure's PNG decodes (Pillow) to the pixels the Agg canvas drew; png_bytes refuses non-RGB input."""
    from PIL import Image

    from pincal.view.figures import FixedLayout, png_bytes, save_figure

    fig, axes = FixedLayout(3.0, 2.0).figure()
    axes[0, 0].plot([0, 1, 2], [1, 3, 2], color="#d95f02")
    path = save_figure(fig, tmp_path / "f.png")
    drawn = np.asarray(fig.canvas.buffer_rgba())
    with Image.open(path) as image:
        assert image.mode == "RGB" and image.size == (330, 220)  # 3 x 2 inches at 110 dpi
        np.testing.assert_array_equal(np.asarray(image), drawn[:, :, :3])
    assert np.all(drawn[:, :, 3] == 255)  # opaque: nothing lost by dropping alpha
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, size=(7, 5, 3), dtype=np.uint8)
    (tmp_path / "n.png").write_bytes(png_bytes(noise, level=6))
    with Image.open(tmp_path / "n.png") as image:
        np.testing.assert_array_equal(np.asarray(image), noise)
    with pytest.raises(ValueError, match="RGB"):
        png_bytes(np.zeros((2, 2, 4), dtype=np.uint8))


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
    save = kind_plots.save_figure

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

    monkeypatch.setattr(kind_plots, "save_figure", keep)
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


@pytest.fixture(scope="module")
def probe_result():
    """A SIMULATED TX60 probe campaign: two spheres and ball-bar pairs (130 rows, 2/3 of the units identify), LM."""
    from conftest import cached_poe

    from pincal.kinematics.poe import PoeModel
    from pincal.measurements.contact_simulation import simulate_contacts
    from pincal.measurements.simulation import TX60_CAMPAIGN_BOX, perturb_joint_placements

    poe = cached_poe("tx60")
    truth = PoeModel.from_pinocchio(perturb_joint_placements(poe.model, 3), poe.tool_frame, poe.base_frame)
    rows = simulate_contacts(poe, truth, ["sphere", "pair"], 130, seed=3, workspace=TX60_CAMPAIGN_BOX).measurements
    ident, valid = rows.split(rows.n_split_units * 2 // 3, seed=0)
    fast = dict(method="lm", error_model="revolute", prior=None, compliance=None)
    return calibrate(poe, ident, validation=valid, frame="probe", **fast)


def test_probe_result_plots_the_spread_per_feature_and_of_the_bar(probe_result, tmp_path, monkeypatch):
    """feature_spread.png of a probe: a bar per sphere, one for all the ball-bar placements, at the report's errors."""
    import pincal.view.kind_plots as kind_plots
    from pincal.identification.metrics import per_pose_errors

    captured = []
    save = kind_plots.save_figure

    def keep(fig, path):
        left, right = fig.axes
        captured.append(
            {
                "bars": {c.get_label(): [b.get_height() for b in c] for c in left.containers},
                "ticks": [t.get_text() for t in left.get_xticklabels()],
                "points": [np.asarray(c.get_offsets())[:, 1] for c in right.collections],
            }
        )
        return save(fig, path)

    monkeypatch.setattr(kind_plots, "save_figure", keep)
    assert [p.name for p in kind_plots.write_kind_plots(probe_result, tmp_path)] == ["feature_spread.png"]
    (figure,) = captured
    r = probe_result
    assert figure["ticks"] == ["ball bar", "feature sphere1", "feature sphere2"]
    problem = r.problem.held_out(r.identification)
    after = np.asarray(per_pose_errors(*problem.errors(r.full_parameters))[0])  # [mm] per item
    ident = r.identification
    n_pairs = sum(f.kind == "pair" and int(np.sum(ident.targets == k)) == 2 for k, f in enumerate(ident.features))
    assert 0 < n_pairs < len(after)
    bar = figure["bars"]["calibrated model, identification rows"][0]  # the pairs' items come last
    np.testing.assert_allclose(bar, np.sqrt(np.mean(after[-n_pairs:] ** 2)), rtol=1e-9)
    calibrated_items = figure["points"][2]  # nominal identification, nominal validation, calibrated identification
    np.testing.assert_allclose(np.sqrt(np.mean(calibrated_items**2)), r.identification_after.rms_mm, rtol=1e-9)


def test_rows_of_a_fixed_frame_have_no_feature_plot(results, tmp_path):
    """Tracker or base-frame rows measure no fixed feature: no feature_spread.png."""
    from pincal.view.kind_plots import write_kind_plots

    assert write_kind_plots(results["lm"], tmp_path) == []
    assert not (tmp_path / "feature_spread.png").exists()


@pytest.mark.skipif(not can_fork(), reason="forked drawing needs Linux and no other thread")
def test_figures_drawn_in_processes_are_the_files_drawn_here(results, tmp_path, monkeypatch):
    """Two drawing processes write the same files, byte for byte and in the same order, as drawing in turn here."""
    if not can_fork():  # another thread started since collection: the drawing would stay here
        pytest.skip("a thread is running: draw_in_processes would not fork")
    pids = draw_in_processes([lambda: [Path(str(os.getpid()))], lambda: [Path(str(os.getpid()))]], 2)
    assert len({str(p) for p in pids}) == 2 and str(os.getpid()) not in {str(p) for p in pids}  # really forked
    (tmp_path / "forked").mkdir()
    (tmp_path / "here").mkdir()
    monkeypatch.setenv(PLOT_PROCESSES_VARIABLE, "2")
    forked = plots.write_result_plots(results["igwo+lm"], tmp_path / "forked")
    monkeypatch.setenv(PLOT_PROCESSES_VARIABLE, "1")
    here = plots.write_result_plots(results["igwo+lm"], tmp_path / "here")
    assert [p.name for p in forked] == [p.name for p in here] and len(here) == 6
    assert [p.parent for p in forked] == [tmp_path / "forked"] * 6
    for a, b in zip(forked, here, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


@pytest.mark.skipif(not can_fork(), reason="forked drawing needs Linux and no other thread")
def test_a_figure_that_fails_in_a_drawing_process_is_raised_with_its_traceback(tmp_path):
    """A job's exception in a forked process reaches the caller as a DrawingError naming it (Ctrl-C as itself)."""

    def good(name):
        path = tmp_path / name
        path.write_text(name)
        return [path]

    def bad():
        raise ValueError("no such colour: mauve")

    assert draw_in_processes([lambda: good("a"), lambda: good("b"), lambda: good("c")], 2) == [
        tmp_path / "a",
        tmp_path / "b",
        tmp_path / "c",
    ]
    with pytest.raises(DrawingError, match="(?s)ValueError: no such colour: mauve"):
        draw_in_processes([lambda: good("d"), bad], 2)
    assert (tmp_path / "d").read_text() == "d"

    def interrupted():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # Ctrl-C in a drawing process is Ctrl-C here, not a fault
        draw_in_processes([lambda: good("e"), interrupted], 2)


def test_plot_processes_reads_its_variable(monkeypatch):
    """PINCAL_PLOT_PROCESSES sets the drawing processes; anything but a positive integer is refused."""
    monkeypatch.setenv(PLOT_PROCESSES_VARIABLE, "3")
    assert plot_processes() == 3
    monkeypatch.delenv(PLOT_PROCESSES_VARIABLE)
    assert 1 <= plot_processes() <= 2
    for text in ("0", "two", "-1"):
        monkeypatch.setenv(PLOT_PROCESSES_VARIABLE, text)
        with pytest.raises(InputError, match=PLOT_PROCESSES_VARIABLE):
            plot_processes()
