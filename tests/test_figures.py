"""Figures say what they show, with units (issue 16, item 4f): every figure has a title, axis
labels with units in parentheses, a legend wherever several things are drawn; the FES protocol
names each train; rasters have a legend; stiffness in N/m everywhere (no N/mm)."""
from __future__ import annotations

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import neuromech as nm  # noqa: E402
from neuromech.result import HILL_COLUMNS, TWITCH_COLUMNS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
UNIT = re.compile(r"\(([^()]+)\)\s*$")     # "force (N)", "k_c (N/m)", "strain eps_c (1)"


def labelled_axes(fig, skip=()):
    return [a for i, a in enumerate(fig.axes) if a.get_label() != "<colorbar>" and i not in skip
            and (a.lines or a.collections or a.images)]


def check_figure(fig, skip=()):
    """A title (the figure's or an axes'), an x label somewhere, every data axes a y label ending
    with its unit in parentheses, a legend on every axes with more than one labelled line."""
    titles = [a.get_title() for a in fig.axes] + [fig._suptitle.get_text() if fig._suptitle else ""]
    assert any(t.strip() for t in titles), "no title"
    axes = labelled_axes(fig, skip)
    assert axes and any(a.get_xlabel() for a in axes), "no x label"
    for a in axes:
        assert UNIT.search(a.get_ylabel()), f"y label without a unit: {a.get_ylabel()!r}"
        x = a.get_xlabel()
        assert not x or UNIT.search(x), f"x label without a unit: {x!r}"
        named = [ln for ln in a.lines if not ln.get_label().startswith("_")]
        if len(named) > 1:
            assert a.get_legend() is not None or any(b.get_legend() for b in fig.axes), "no legend"
    for a in fig.axes:
        assert "N/mm" not in a.get_ylabel() + a.get_xlabel()


def _result(model):
    t = np.linspace(0.0, 1.0, 101)
    cols = HILL_COLUMNS if model == "hill" else TWITCH_COLUMNS
    return nm.Result(model, {c: (t if c == "time_s" else np.sin(t) + 1.0) for c in cols})


@pytest.mark.parametrize("model", ["hill", "twitch", "fatigue"])
def test_result_plot(model):
    res = _result("hill" if model == "fatigue" else model)
    if model == "fatigue":
        from neuromech.result import FATIGUE_COLUMNS

        res.series.update({c: np.linspace(0, 0.1, 101) for c in FATIGUE_COLUMNS})
    fig = res.plot()
    check_figure(fig)
    if model != "twitch":
        assert fig.axes[1].get_ylabel() == "k_c (N/m)"
        # plotted as N/m: the values on the axis are those of the column
        assert np.allclose(fig.axes[1].lines[0].get_ydata(), np.sin(np.linspace(0, 1, 101)) + 1.0)
    plt.close(fig)


def test_fes_protocol_figure_names_every_train():
    from neuromech.studies.fes_protocol import protocol_figure, protocol_trains

    trains = protocol_trains()
    t = np.linspace(0, 27.5, 500)
    res = nm.Result("twitch", {c: (t if c == "time_s" else 1.0 + 0 * t) for c in TWITCH_COLUMNS})
    fig = protocol_figure(res, trains)
    check_figure(fig)
    labels = [txt.get_text() for txt in fig.axes[0].get_legend().get_texts()]
    for j, tr in enumerate(trains):
        assert any(lab.startswith(f"train {j + 1}: {tr.intensity_mA:g} mA") for lab in labels), labels
    plt.close(fig)


def test_recruitment_rasters_have_legends(tmp_path, monkeypatch):
    from neuromech.studies import _common, recruitment

    figs = []
    real = _common.save

    def keep(fig, folder, name):
        check_figure(fig)
        figs.append((name, [t.get_text() for a in fig.axes if a.get_legend() for t in a.get_legend().get_texts()]))
        return real(fig, folder, name)

    monkeypatch.setattr(recruitment, "save", keep)
    recruitment.run(tmp_path)
    assert [n for n, _ in figs] == ["fig2_voluntary_raster.png", "fig3_evoked_raster.png"]
    for name, labels in figs:
        assert {"discharges of type-S units", "discharges of type-FF units"} <= set(labels), labels
    assert "drive E(t) (right axis)" in figs[0][1]


def test_drive_and_identification_plots():
    import estimation as est

    k = 11
    t = np.linspace(0, 2, k)
    d = est.DriveEstimate(t, 10 * t, np.ones(k), 10 * t - 1, 10 * t + 1, t, t, "mvc_percent",
                          np.full((5, k), 8.0), 0.01, 0.01)
    fig = d.plot()
    check_figure(fig)
    assert fig.axes[0].get_ylabel() == "force (% MVC)"
    plt.close(fig)


def test_no_stiffness_in_N_per_mm_anywhere():
    """One unit for stiffness in every figure and printout: N/m (the columns' unit)."""
    hits = []
    for folder in ("neuromech", "estimation", "ocp", "batch", "examples", "benchmarks"):
        for p in (ROOT / folder).rglob("*.py"):
            if "N/mm" in p.read_text():
                hits.append(str(p.relative_to(ROOT)))
    assert not hits
