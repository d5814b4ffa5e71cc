"""What the figures show a reader: titles that name the event, plain log-axis labels, legend
entries only for what is drawn, bands inside the axes, a colour bar as tall as its map and
the ground track's ends marked. The figures are caught before they are closed."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from kiseki import plots as kp  # noqa: E402
from kiseki.sensors import Sensor  # noqa: E402

EVENT = "FIREBALL, 2024-03-10T21:33:20 UTC"


@pytest.fixture
def figures(monkeypatch, tmp_path):
    """Every figure a plot function makes, laid out and drawn, instead of written."""
    caught = []

    def keep(fig, path):
        kp._wrap_titles(fig)
        fig.tight_layout()
        fig.canvas.draw()
        caught.append(fig)
        return path

    monkeypatch.setattr(kp, "_save", keep)
    yield caught
    kp._pyplot().close("all")


def _fireball(tmp_path, figures):
    t = np.linspace(0.0, 8.0, 50)
    lat, lon = np.linspace(48.95, 48.52, 50), np.linspace(10.05, 10.98, 50)
    h = np.linspace(90e3, 20e3, 50)
    speed = np.linspace(20e3, 8e3, 50)
    beta = np.linspace(5.5, 90.0, 50)  # under two decades: minor ticks get labels
    stations = [Sensor("CAM1", 48.78, 9.18, 300.0, 30.0), Sensor("CAM2", 49.45, 11.07, 300.0,
                                                               30.0)]
    kp.fireball_plots(t, lat, lon, h, speed, 0.01 * speed, beta, 0.05 * beta, stations,
                      tmp_path, event=EVENT)
    speed_height, beta_fig, ground = figures
    return speed_height, beta_fig, ground


def _texts(fig) -> str:
    parts = [fig._suptitle.get_text() if fig._suptitle else ""]
    parts += [ax.get_title() for ax in fig.axes]
    return " ".join(" ".join(parts).split())


def test_titles_name_the_event(tmp_path, figures):
    for fig in _fireball(tmp_path, figures):
        assert EVENT in _texts(fig)


def test_log_axes_are_labelled_with_plain_numbers(tmp_path, figures):
    _, beta_fig, _ = _fireball(tmp_path, figures)
    ax = beta_fig.axes[0]
    labels = [t.get_text() for t in ax.get_yticklabels() + ax.get_yticklabels(minor=True)]
    shown = [s for s in labels if s]
    assert shown and all(s.replace(".", "").isdigit() for s in shown), shown
    assert "10" in shown or "20" in shown  # a minor tick labelled, as plain text


def test_ground_track_marks_its_ends_and_its_colour_bar_is_as_tall_as_the_map(tmp_path,
                                                                              figures):
    *_, ground = _fireball(tmp_path, figures)
    ax = ground.axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["first point, 90.0 km", "last point, 20.0 km"]
    [cax] = ax.child_axes  # the inset beside the map
    assert cax.get_ylabel() == "height [km]"
    renderer = ground.canvas.get_renderer()
    map_box = ax.get_window_extent(renderer)
    bar_box = cax.get_window_extent(renderer)
    assert bar_box.height == pytest.approx(map_box.height, rel=0.01)
    assert bar_box.y0 == pytest.approx(map_box.y0, abs=1.0)


def _innovations(tmp_path, noise, sigma=None, residual=None):
    k, s = 40, 2
    t = np.arange(k, dtype=float)
    rng = np.random.default_rng(1)
    r = rng.normal(0.0, 30.0, (k, s, 2)) if residual is None else residual
    r[1::2, 0] = np.nan  # two cameras on alternate epochs, as real networks are
    r[0::2, 1] = np.nan
    return kp.innovation_figure(t, r, sigma, noise, np.zeros((k, s), bool), ["A", "B"],
                                f"{EVENT}: innovations", tmp_path / "x.png",
                                "time [s]")


def test_a_noise_band_unknown_has_no_legend_entry(tmp_path, figures):
    _innovations(tmp_path, np.full((40, 2), np.nan), sigma=np.full((40, 2, 2), 40.0))
    [fig] = figures
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "±3σ noise" not in labels and "±3σ innovation" in labels


def test_the_noise_band_is_drawn_for_cameras_on_alternate_epochs(tmp_path, figures):
    _innovations(tmp_path, np.full((40, 2), 30.0))
    [fig] = figures
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
        assert len(lines) == 2
        for ln in lines:  # a line, not single points between NaNs that draw nothing
            y = np.asarray(ln.get_ydata(), dtype=float)
            assert y.size == 20 and np.all(np.abs(y) == 90.0)
        assert ax.get_ylim()[1] > 90.0


def test_the_innovation_band_stays_inside_the_axes(tmp_path, figures):
    sigma = np.full((40, 2, 2), 20.0)
    sigma[:2] = 2000.0  # the first epochs' wide band may run off the axis
    sigma[-10:] = 100.0  # the band as it settles (300 at 3 sigma) must not
    residual = np.random.default_rng(2).normal(0.0, 10.0, (40, 2, 2))
    _innovations(tmp_path, np.full((40, 2), np.nan), sigma=sigma, residual=residual)
    [fig] = figures
    for ax in fig.axes:
        assert ax.get_ylim()[1] >= 300.0 and ax.get_ylim()[1] < 2000.0
