"""Figures drawn with OpenCV (addon/review/plots.py): what they show is what they were given."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from addon.review import plots

BAR = np.array(plots.BAR, np.uint8)


def bar_heights(figure: np.ndarray) -> list[int]:
    """The height in px of each run of bar-coloured columns, left to right."""
    is_bar = np.all(figure == BAR, axis=2)
    columns = is_bar.sum(axis=0)
    heights, run = [], []
    for height in columns:
        if height:
            run.append(int(height))
        elif run:
            heights.append(max(run))
            run = []
    if run:
        heights.append(max(run))
    return heights


def test_nice_ticks_are_round_and_cover_the_range():
    assert list(plots.nice_ticks(0, 1, 5)) == pytest.approx([0, 0.2, 0.4, 0.6, 0.8, 1.0])
    assert list(plots.nice_ticks(-3.3, 17, 4)) == pytest.approx([0, 5, 10, 15])
    ticks = plots.nice_ticks(0.0123, 0.0789, 5)
    assert ticks[0] >= 0.0123 and ticks[-1] <= 0.0789 and len(ticks) >= 3
    assert plots.tick_label(0.5, 0.1) == "0.5" and plots.tick_label(2000, 1000) == "2000"
    assert plots.nice_ticks(float("nan"), 1).size == 0


def test_histogram_bars_are_proportional_to_the_counts():
    values = [0.5] * 10 + [1.5] * 20 + [2.5] * 40 + [float("nan")]
    figure = plots.histogram(values, bins=3, value_range=(0, 3), title="t", x_label="x", size=(480, 320))
    assert figure.shape == (320, 480, 3) and figure.dtype == np.uint8
    heights = bar_heights(figure)
    assert len(heights) == 3
    assert heights[1] / heights[0] == pytest.approx(2.0, abs=0.1)
    assert heights[2] / heights[0] == pytest.approx(4.0, abs=0.2)


def test_histogram_threshold_line_is_drawn_where_the_value_is():
    figure = plots.histogram(np.linspace(0, 1, 101), bins=10, value_range=(0, 1), threshold=0.5)
    red = np.all(figure == np.array(plots.THRESHOLD, np.uint8), axis=2)
    columns = np.flatnonzero(red.sum(axis=0) > 50)
    bars = np.flatnonzero(np.all(figure == BAR, axis=2).any(axis=0))
    middle = (bars.min() + bars.max()) / 2
    assert columns.size and abs(columns.mean() - middle) < 3


def test_figures_without_data_say_so_instead_of_failing():
    for figure in (plots.histogram([]), plots.histogram([np.nan, np.inf]),
                   plots.curves([0, 1], {"a": [np.nan, np.nan]}), plots.heat_map(np.full((4, 4), np.nan))):
        assert figure.dtype == np.uint8 and (figure < 128).any()


def test_curves_draw_each_series_in_its_own_colour():
    x = np.linspace(0, 1, 50)
    figure = plots.curves(x, {"up": x, "down": 1 - x}, title="two", size=(400, 300))
    for colour in plots.PALETTE[:2]:
        assert np.all(figure == np.array(colour, np.uint8), axis=2).sum() > 100
    with pytest.raises(ValueError, match="has 3 values for 50"):
        plots.curves(x, {"bad": [1, 2, 3]})


def test_heat_map_colours_follow_the_field_and_the_colour_bar():
    field = np.tile(np.linspace(0.0, 2.0, 64), (32, 1))  # grows to the right
    figure = plots.heat_map(field, title="ramp", size=(600, 360))
    low = cv2.applyColorMap(np.array([[0]], np.uint8), plots.COLOUR_MAP)[0, 0]
    high = cv2.applyColorMap(np.array([[255]], np.uint8), plots.COLOUR_MAP)[0, 0]
    row = figure[120]
    left = np.flatnonzero(np.all(row == low, axis=1))
    right = np.flatnonzero(np.all(row == high, axis=1))
    assert left.size and right.size and left.max() < right.min()


def test_heat_map_arrows_and_outline_are_drawn():
    field = np.zeros((40, 60))
    plain = plots.heat_map(field)
    points = np.array([[30.0, 20.0]])
    with_arrow = plots.heat_map(field, arrows=(points, np.array([[1.0, 0.0]])),
                                outline=np.array([[5, 5], [55, 5], [55, 35], [5, 35]], float))
    assert (np.abs(with_arrow.astype(int) - plain.astype(int)).sum(axis=2) > 0).sum() > 200
    with pytest.raises(ValueError, match="2-D field"):
        plots.heat_map(np.zeros(5))
    with pytest.raises(ValueError, match="1 arrow points for 2 vectors"):
        plots.heat_map(field, arrows=(points, np.zeros((2, 2))))


def test_coloured_points_sit_where_they_belong():
    image = np.zeros((100, 200), np.uint8)
    figure = plots.coloured_points(image, [[100.0, 50.0]], [1.0], vmax=1.0, radius=4)
    top = cv2.applyColorMap(np.array([[255]], np.uint8), plots.COLOUR_MAP)[0, 0]
    ys, xs = np.nonzero(np.all(figure == top, axis=2))
    dot = (ys < figure.shape[0] - 20) & (xs < figure.shape[1] - 120)  # not the colour bar
    assert dot.sum() > 10
    # the image (200 px) is shown 320 px wide from x = 74: pixel 100 lands at 74 + 100.5 * 1.6
    assert xs[dot].mean() == pytest.approx(74 + 100.5 * 1.6, abs=1.5)
    with pytest.raises(ValueError, match="1 points for 2 values"):
        plots.coloured_points(image, [[1.0, 1.0]], [1.0, 2.0])


def test_side_by_side_and_png_round_trip(tmp_path):
    grey = np.full((20, 30), 100, np.uint8)
    colour = np.zeros((10, 40, 3), np.uint8)
    row = plots.side_by_side([grey, colour], gap=5)
    assert row.shape == (20, 75, 3)
    assert (row[:, 30:35] == 255).all() and (row[:10, 35:] == 0).all() and (row[10:, 35:] == 255).all()
    decoded = cv2.imdecode(np.frombuffer(plots.png_bytes(row), np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(decoded, row)
    deep = (np.arange(64, dtype=np.uint16).reshape(8, 8) * 1000)
    assert np.array_equal(cv2.imdecode(np.frombuffer(plots.png_bytes(deep), np.uint8), cv2.IMREAD_UNCHANGED), deep)


def test_write_png_only_replaces_a_file_with_a_complete_one(tmp_path):
    path = tmp_path / "figure.png"
    path.write_bytes(b"old")
    with pytest.raises(ValueError):
        plots.write_png(path, np.zeros((4, 4, 2), np.uint8))  # not an image: nothing written
    assert path.read_bytes() == b"old" and os.listdir(tmp_path) == ["figure.png"]
    plots.write_png(path, plots.histogram([1, 2, 3]))
    assert cv2.imread(str(path)).shape == (400, 640, 3) and os.listdir(tmp_path) == ["figure.png"]


def test_bad_sizes_and_images_are_refused():
    with pytest.raises(ValueError, match="160x120 to 8192x8192"):
        plots.histogram([1], size=(10, 10))
    with pytest.raises(ValueError, match="bins 0"):
        plots.histogram([1], bins=0)
    with pytest.raises(ValueError, match="int64 values"):
        plots.side_by_side([np.zeros((4, 4), np.int64)])
