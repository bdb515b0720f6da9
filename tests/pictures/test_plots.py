"""Charts draw values where they are, never clamped to the axis."""

import numpy as np

from dreamplan.pictures.plots import axis_range, bar_chart, line_chart

BLUE = np.array([40, 90, 200])  # the first series' colour


def _marker_rows(img: np.ndarray) -> np.ndarray:
    """Rows of the plot area (left of the legend) holding the first series' colour."""
    area = img[:, :380]
    return np.nonzero((area == BLUE).all(-1).any(1))[0]


def test_axis_widens_to_hold_values():
    assert axis_range([40.0, 90.0], 50.0, 100.0) == (40.0, 100.0)
    assert axis_range([55.0, 101.0], 50.0, 100.0) == (50.0, 110.0)
    assert axis_range([None, 60.0], 50.0, 100.0) == (50.0, 100.0)
    assert axis_range([], 50.0, 100.0) == (50.0, 100.0)


def _marker_y(img: np.ndarray, x: int) -> float:
    """Centre row of the first series' marker drawn at column x."""
    col = (img[:, x - 1 : x + 2] == BLUE).all(-1).any(1)
    return float(np.median(np.nonzero(col)[0]))


def test_line_chart_draws_a_low_value_below_the_preferred_axis_minimum():
    img = line_chart([1, 2, 3], {"s": [40.0, 80.0, 100.0]}, "t", "x", ymin=50.0)
    x0, x1 = 60, img.shape[1] - 170
    ys = [_marker_y(img, round(x0 + (x1 - x0) * (k + 0.5) / 3)) for k in range(3)]
    # heights are linear in the value: 40 -> 80 is twice 80 -> 100 (clamped at 50 it would be 1.5 times)
    assert abs((ys[0] - ys[1]) / (ys[1] - ys[2]) - 2.0) < 0.1


def test_bar_chart_handles_values_above_the_axis_maximum():
    img = bar_chart(["a"], {"s": [120.0]}, {}, "t", ymax=100.0)
    rows = _marker_rows(img)
    assert rows.size and rows.min() >= 40  # the bar starts inside the plot area, not above it
