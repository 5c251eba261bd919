"""Figures for reviews and reports, drawn with OpenCV (which the extension bundles already).

Every function returns a ``uint8`` BGR image (OpenCV's order) with a title, axes with "nice"
tick values and labels, so that a figure can be read without its caption:

* ``histogram``: counts of values in bins, with an optional threshold line;
* ``curves``: one or more curves over a common x, with a legend;
* ``heat_map``: a scalar field over an image (e.g. distortion displacement in px), with a colour
  bar, optional arrows (a vector field, scaled to be visible, the scale written on the figure)
  and an optional outline (e.g. a lens's valid region);
* ``coloured_points``: points over an image, coloured by a value, with a colour bar.

``side_by_side`` puts figures in a row, ``png_bytes`` encodes one and ``write_png`` writes one
so that an existing file is only replaced by a complete new one.

Not-a-number and infinite values are left out of every figure (and counted in its title when
any were); a figure with no finite value says "no data" instead of failing.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..calibration import files

BACKGROUND = (255, 255, 255)
INK = (40, 40, 40)
GRID = (225, 225, 225)
#: curve colours (BGR): blue, orange, green, red, purple, brown
PALETTE = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148), (75, 86, 140))
BAR = (180, 119, 31)
THRESHOLD = (40, 39, 214)
COLOUR_MAP = cv2.COLORMAP_VIRIDIS

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_TEXT_SCALE = 0.45
_TITLE_SCALE = 0.55


def nice_ticks(low: float, high: float, count: int = 5) -> np.ndarray:
    """About ``count`` round tick values (steps of 1, 2 or 5 times a power of ten) covering
    ``[low, high]``; ticks outside the range are left out."""
    low, high = float(low), float(high)
    if not (math.isfinite(low) and math.isfinite(high)):
        return np.zeros(0)
    if high <= low:
        return np.array([low])
    raw = (high - low) / max(count, 1)
    power = 10.0 ** math.floor(math.log10(raw))
    step = min((m * power for m in (1.0, 2.0, 5.0, 10.0)), key=lambda s: abs(math.log(s / raw)))
    first = math.ceil(low / step - 1e-9) * step
    ticks = first + step * np.arange(int(math.floor((high - first) / step + 1e-9)) + 1)
    return np.where(np.abs(ticks) < step * 1e-9, 0.0, ticks)


def tick_label(value: float, step: float) -> str:
    """``value`` with as many decimals as the tick step needs (none for whole steps)."""
    decimals = max(0, -int(math.floor(math.log10(step) + 1e-9))) if step > 0 else 0
    return f"{value:.{decimals}f}"


def _text_size(text: str, scale: float = _TEXT_SCALE) -> tuple[int, int]:
    (width, height), _base = cv2.getTextSize(text, _FONT, scale, 1)
    return width, height


def _put(canvas, text: str, x: float, y: float, scale: float = _TEXT_SCALE, colour=INK, align: str = "left") -> None:
    """Text with its baseline at ``y``; ``align`` is left, centre or right of ``x``."""
    width, _height = _text_size(text, scale)
    if align == "centre":
        x -= width / 2
    elif align == "right":
        x -= width
    cv2.putText(canvas, text, (int(round(x)), int(round(y))), _FONT, scale, colour, 1, cv2.LINE_AA)


def _put_vertical(canvas, text: str, x: int, y_centre: int, scale: float = _TEXT_SCALE) -> None:
    """Text read bottom to top (an axis label), centred on ``y_centre``, left edge at ``x``."""
    width, height = _text_size(text, scale)
    strip = np.full((height + 8, width + 4, 3), BACKGROUND, np.uint8)
    cv2.putText(strip, text, (2, height + 2), _FONT, scale, INK, 1, cv2.LINE_AA)
    strip = cv2.rotate(strip, cv2.ROTATE_90_COUNTERCLOCKWISE)
    top = max(0, y_centre - strip.shape[0] // 2)
    bottom = min(canvas.shape[0], top + strip.shape[0])
    right = min(canvas.shape[1], x + strip.shape[1])
    canvas[top:bottom, x:right] = strip[: bottom - top, : right - x]


def _finite(values) -> tuple[np.ndarray, int]:
    array = np.asarray(values, dtype=np.float64).ravel()
    keep = np.isfinite(array)
    return array[keep], int(array.size - keep.sum())


def _with_dropped(title: str, dropped: int) -> str:
    return f"{title} ({dropped} non-finite left out)" if dropped else title


def _size(size, name: str = "size") -> tuple[int, int]:
    width, height = (int(v) for v in size)
    if width < 160 or height < 120 or width > 8192 or height > 8192:
        raise ValueError(f"{name} {width}x{height}: a figure is 160x120 to 8192x8192 px")
    return width, height


class _Axes:
    """A plot area in a canvas: data coordinates to pixels, and the frame, ticks and labels."""

    def __init__(self, canvas, box, x_range, y_range, y_down: bool = False):
        self.canvas = canvas
        self.left, self.top, self.right, self.bottom = box
        self.x0, self.x1 = self._widen(*x_range)
        self.y0, self.y1 = self._widen(*y_range)
        self.y_down = y_down

    @staticmethod
    def _widen(low, high):
        low, high = float(low), float(high)
        if high > low:
            return low, high
        pad = max(abs(low) * 0.05, 0.5)
        return low - pad, high + pad

    def px(self, x, y):
        u = self.left + (np.asarray(x, float) - self.x0) / (self.x1 - self.x0) * (self.right - self.left)
        t = (np.asarray(y, float) - self.y0) / (self.y1 - self.y0)
        v = self.top + t * (self.bottom - self.top) if self.y_down else self.bottom - t * (self.bottom - self.top)
        return u, v

    def frame(self, x_label: str, y_label: str, grid: bool = True) -> None:
        canvas = self.canvas
        x_ticks = nice_ticks(self.x0, self.x1, max(2, (self.right - self.left) // 90))
        y_ticks = nice_ticks(self.y0, self.y1, max(2, (self.bottom - self.top) // 60))
        x_step = x_ticks[1] - x_ticks[0] if len(x_ticks) > 1 else 1.0
        y_step = y_ticks[1] - y_ticks[0] if len(y_ticks) > 1 else 1.0
        for value in x_ticks:
            u, _ = self.px(value, self.y0)
            u = int(round(float(u)))
            if grid:
                cv2.line(canvas, (u, self.top), (u, self.bottom), GRID, 1)
            cv2.line(canvas, (u, self.bottom), (u, self.bottom + 4), INK, 1)
            _put(canvas, tick_label(value, x_step), u, self.bottom + 18, align="centre")
        for value in y_ticks:
            _, v = self.px(self.x0, value)
            v = int(round(float(v)))
            if grid:
                cv2.line(canvas, (self.left, v), (self.right, v), GRID, 1)
            cv2.line(canvas, (self.left - 4, v), (self.left, v), INK, 1)
            _put(canvas, tick_label(value, y_step), self.left - 7, v + 4, align="right")
        cv2.rectangle(canvas, (self.left, self.top), (self.right, self.bottom), INK, 1)
        if x_label:
            _put(canvas, x_label, (self.left + self.right) / 2, self.bottom + 38, align="centre")
        if y_label:
            _put_vertical(canvas, y_label, 4, (self.top + self.bottom) // 2)


def _canvas(width: int, height: int, title: str):
    canvas = np.full((height, width, 3), BACKGROUND, np.uint8)
    if title:
        _put(canvas, title, width / 2, 22, _TITLE_SCALE, align="centre")
    return canvas


def _no_data(canvas, box) -> np.ndarray:
    left, top, right, bottom = box
    cv2.rectangle(canvas, (left, top), (right, bottom), GRID, 1)
    _put(canvas, "no data", (left + right) / 2, (top + bottom) / 2, _TITLE_SCALE, align="centre")
    return canvas


def histogram(values, *, bins: int = 40, value_range=None, title: str = "", x_label: str = "",
              y_label: str = "count", size=(640, 400), threshold: float | None = None) -> np.ndarray:
    """Counts of the finite ``values`` in ``bins`` equal bins over ``value_range`` (default:
    their minimum to maximum; values outside it are counted in the end bins). ``threshold``
    draws a labelled vertical line (e.g. a pass limit)."""
    width, height = _size(size)
    if not 1 <= int(bins) <= 10000:
        raise ValueError(f"bins {bins}: 1 to 10000")
    data, dropped = _finite(values)
    canvas = _canvas(width, height, _with_dropped(title, dropped))
    box = (74, 36, width - 16, height - 50)
    if data.size == 0:
        return _no_data(canvas, box)
    low, high = (float(data.min()), float(data.max())) if value_range is None else (float(v) for v in value_range)
    if threshold is not None and math.isfinite(threshold) and value_range is None:
        high = max(high, float(threshold))
    if not high > low:
        low, high = _Axes._widen(low, high)
    counts, edges = np.histogram(np.clip(data, low, high), bins=int(bins), range=(low, high))
    axes = _Axes(canvas, box, (low, high), (0.0, max(1.0, counts.max() * 1.08)))
    axes.frame(x_label, y_label)
    for count, a, b in zip(counts, edges[:-1], edges[1:]):
        if count:
            (u0, u1), (v0, v1) = axes.px([a, b], [0.0, count])
            left, right = int(round(float(u0))), int(round(float(u1)))
            right = right - 2 if right - left > 3 else right - 1  # a white gap between bars
            cv2.rectangle(canvas, (left, int(round(float(v1)))), (max(right, left), int(round(float(v0)))), BAR, -1)
    if threshold is not None and math.isfinite(threshold):
        u, _ = axes.px(threshold, 0.0)
        u = int(round(float(u)))
        if axes.left <= u <= axes.right:
            for v in range(axes.top, axes.bottom, 8):
                cv2.line(canvas, (u, v), (u, min(v + 4, axes.bottom)), THRESHOLD, 2)
            _put(canvas, f"{threshold:g}", u + 4, axes.top + 14, colour=THRESHOLD)
    return canvas


def curves(x, ys: dict, *, title: str = "", x_label: str = "", y_label: str = "", size=(640, 400)) -> np.ndarray:
    """Each ``ys[label]`` (an array as long as ``x``) as a polyline over ``x``, with a legend.
    A non-finite point breaks its curve there."""
    width, height = _size(size)
    xs = np.asarray(x, dtype=np.float64).ravel()
    series = {}
    for label, y in ys.items():
        y = np.asarray(y, dtype=np.float64).ravel()
        if y.shape != xs.shape:
            raise ValueError(f"curve {label!r} has {y.size} values for {xs.size} x values")
        series[str(label)] = y
    canvas = _canvas(width, height, title)
    box = (74, 36, width - 16, height - 50)
    finite = [np.isfinite(xs) & np.isfinite(y) for y in series.values()]
    if not series or not any(f.any() for f in finite):
        return _no_data(canvas, box)
    x_all = np.concatenate([xs[f] for f in finite])
    y_all = np.concatenate([y[f] for y, f in zip(series.values(), finite)])
    pad = (y_all.max() - y_all.min()) * 0.05
    axes = _Axes(canvas, box, (x_all.min(), x_all.max()), (y_all.min() - pad, y_all.max() + pad))
    axes.frame(x_label, y_label)
    for index, ((label, y), ok) in enumerate(zip(series.items(), finite)):
        colour = PALETTE[index % len(PALETTE)]
        u, v = axes.px(xs, y)
        points = np.stack([u, v], axis=1)
        # one polyline per run of finite points
        breaks = np.flatnonzero(np.diff(ok.astype(np.int8)) != 0) + 1
        for run, good in zip(np.split(points, breaks), np.split(ok, breaks)):
            if good.all() and len(run) > 1:
                cv2.polylines(canvas, [np.round(run * 16).astype(np.int32)], False, colour, 2, cv2.LINE_AA, shift=4)
            elif good.all():
                cv2.circle(canvas, tuple(int(c) for c in np.round(run[0])), 2, colour, -1, cv2.LINE_AA)
        legend_y = axes.top + 18 + 18 * index
        cv2.line(canvas, (axes.left + 10, legend_y - 4), (axes.left + 34, legend_y - 4), colour, 2, cv2.LINE_AA)
        _put(canvas, label, axes.left + 40, legend_y)
    return canvas


def _colour_bar(canvas, box, low: float, high: float, unit: str) -> None:
    """A vertical colour bar of ``COLOUR_MAP`` in ``box``, ``low`` at the bottom, with ticks."""
    left, top, right, bottom = box
    ramp = np.linspace(255, 0, bottom - top).astype(np.uint8).reshape(-1, 1)
    bar = cv2.applyColorMap(np.repeat(ramp, right - left, axis=1), COLOUR_MAP)
    canvas[top:bottom, left:right] = bar
    cv2.rectangle(canvas, (left, top), (right, bottom), INK, 1)
    axes = _Axes(canvas, (left, top, right, bottom), (0, 1), (low, high))
    ticks = nice_ticks(axes.y0, axes.y1, max(2, (bottom - top) // 50))
    step = ticks[1] - ticks[0] if len(ticks) > 1 else 1.0
    for value in ticks:
        _, v = axes.px(0, value)
        v = int(round(float(v)))
        cv2.line(canvas, (right, v), (right + 4, v), INK, 1)
        _put(canvas, tick_label(value, step), right + 7, v + 4)
    if unit:
        _put(canvas, unit, (left + right) / 2, top - 6, align="centre")


def _colours(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """``COLOUR_MAP`` colours (N, 3) of ``values`` scaled from ``[low, high]`` to the map's ends."""
    span = high - low if high > low else 1.0
    levels = np.clip(np.round((values - low) / span * 255), 0, 255).astype(np.uint8).reshape(-1, 1)
    return cv2.applyColorMap(levels, COLOUR_MAP).reshape(-1, 3)


def _fit(image_width: int, image_height: int, box_width: int, box_height: int) -> float:
    return min(box_width / image_width, box_height / image_height)


def heat_map(field, *, title: str = "", unit: str = "px", size=None, arrows=None, outline=None,
             value_range=None) -> np.ndarray:
    """The scalar ``field`` (H, W), one value per image pixel (e.g. the displacement of each
    pixel from the pinhole part, in px), coloured with a colour bar in ``unit``, axes in image
    pixels (x right, y down). ``arrows`` is ``(points (N, 2), vectors (N, 2))`` in image pixels:
    drawn scaled so that the longest is about a twelfth of the image (the scale is written on
    the figure). ``outline`` is a closed polyline (N, 2) in image pixels. ``size`` is the figure
    size (default: the image scaled to fit 720 px wide). Non-finite values are drawn grey."""
    data = np.asarray(field, dtype=np.float64)
    if data.ndim != 2 or data.shape[0] < 2 or data.shape[1] < 2:
        raise ValueError(f"a heat map needs a 2-D field of at least 2x2 values, not shape {data.shape}")
    rows, cols = data.shape
    if size is None:
        plot_width = 560
        size = (plot_width + 160, int(plot_width * rows / cols) + 90)
    width, height = _size(size)
    finite, dropped = _finite(data)
    canvas = _canvas(width, height, _with_dropped(title, dropped))
    area = (74, 36, width - 110, height - 50)
    scale = _fit(cols, rows, area[2] - area[0], area[3] - area[1])
    shown_w, shown_h = max(1, int(cols * scale)), max(1, int(rows * scale))
    left, top = area[0], area[1]
    if finite.size == 0:
        return _no_data(canvas, (left, top, left + shown_w, top + shown_h))
    low, high = (float(finite.min()), float(finite.max())) if value_range is None else (float(v) for v in value_range)
    colours = _colours(np.nan_to_num(data, nan=low, posinf=high, neginf=low).ravel(), low, high).reshape(rows, cols, 3)
    colours[~np.isfinite(data)] = (160, 160, 160)
    canvas[top:top + shown_h, left:left + shown_w] = cv2.resize(colours, (shown_w, shown_h),
                                                                interpolation=cv2.INTER_NEAREST)
    # axes in image pixels: pixel centre i at left + (i + 0.5) * scale
    axes = _Axes(canvas, (left, top, left + shown_w, top + shown_h), (-0.5, cols - 0.5), (-0.5, rows - 0.5),
                 y_down=True)
    axes.frame("x (px)", "y (px)", grid=False)
    if outline is not None:
        line = np.asarray(outline, dtype=np.float64).reshape(-1, 2)
        line = line[np.isfinite(line).all(axis=1)]
        if len(line) > 1:
            u, v = axes.px(line[:, 0], line[:, 1])
            points = np.round(np.stack([u, v], axis=1) * 16).astype(np.int32)
            cv2.polylines(canvas, [points], True, (255, 255, 255), 3, cv2.LINE_AA, shift=4)
            cv2.polylines(canvas, [points], True, (0, 0, 0), 1, cv2.LINE_AA, shift=4)
    if arrows is not None:
        _arrows(canvas, axes, scale, cols, rows, *arrows)
    _colour_bar(canvas, (width - 90, top + 14, width - 72, top + shown_h), low, high, unit)
    return canvas


def _arrows(canvas, axes: _Axes, scale: float, cols: int, rows: int, points, vectors) -> None:
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    vectors = np.asarray(vectors, dtype=np.float64).reshape(-1, 2)
    if points.shape != vectors.shape:
        raise ValueError(f"{len(points)} arrow points for {len(vectors)} vectors")
    keep = np.isfinite(points).all(axis=1) & np.isfinite(vectors).all(axis=1)
    points, vectors = points[keep], vectors[keep]
    lengths = np.hypot(vectors[:, 0], vectors[:, 1])
    if lengths.size == 0 or lengths.max() <= 0:
        return
    gain = max(cols, rows) / 12.0 / lengths.max()
    u0, v0 = axes.px(points[:, 0], points[:, 1])
    u1, v1 = axes.px(points[:, 0] + gain * vectors[:, 0], points[:, 1] + gain * vectors[:, 1])
    for a, b, c, d in zip(u0, v0, u1, v1):
        cv2.arrowedLine(canvas, (int(round(a)), int(round(b))), (int(round(c)), int(round(d))), (255, 255, 255), 1,
                        cv2.LINE_AA, tipLength=0.25)
    _put(canvas, f"arrows x{gain:.3g}", axes.right, axes.bottom + 38, align="right")


def coloured_points(image, points, values, *, vmax: float | None = None, title: str = "", unit: str = "px",
                    radius: int = 3) -> np.ndarray:
    """``image`` (grey or BGR, any size; shown dimmed) with a dot at each of ``points``
    (N, 2, image pixels) coloured by ``values`` from 0 (or their minimum, when negative) to
    ``vmax`` (default: their maximum; larger values take the top colour), with a colour bar."""
    picture = _bgr(image)
    rows, cols = picture.shape[:2]
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    values = np.asarray(values, dtype=np.float64).ravel()
    if len(points) != len(values):
        raise ValueError(f"{len(points)} points for {len(values)} values")
    keep = np.isfinite(points).all(axis=1) & np.isfinite(values)
    dropped = int(len(values) - keep.sum())
    points, values = points[keep], values[keep]
    plot_width = min(720, max(320, cols))
    shown_w = plot_width
    shown_h = max(1, int(round(rows * shown_w / cols)))
    width, height = shown_w + 184, shown_h + 90
    canvas = _canvas(width, height, _with_dropped(title, dropped))
    left, top = 74, 36
    dim = cv2.addWeighted(picture, 0.55, np.full_like(picture, 255), 0.45, 0)
    canvas[top:top + shown_h, left:left + shown_w] = cv2.resize(dim, (shown_w, shown_h), interpolation=cv2.INTER_AREA)
    axes = _Axes(canvas, (left, top, left + shown_w, top + shown_h), (-0.5, cols - 0.5), (-0.5, rows - 0.5),
                 y_down=True)
    axes.frame("x (px)", "y (px)", grid=False)
    low = min(0.0, float(values.min())) if values.size else 0.0
    high = float(vmax) if vmax is not None else (float(values.max()) if values.size else 1.0)
    if not high > low:
        high = low + 1.0
    if values.size:
        colours = _colours(values, low, high)
        u, v = axes.px(points[:, 0], points[:, 1])
        for a, b, colour in zip(u, v, colours):
            centre = (int(round(a)), int(round(b)))
            cv2.circle(canvas, centre, radius + 1, (0, 0, 0), -1, cv2.LINE_AA)
            cv2.circle(canvas, centre, radius, tuple(int(c) for c in colour), -1, cv2.LINE_AA)
    else:
        _put(canvas, "no points", left + shown_w / 2, top + shown_h / 2, _TITLE_SCALE, align="centre")
    _colour_bar(canvas, (width - 100, top + 14, width - 82, top + shown_h), low, high, unit)
    return canvas


def _bgr(image) -> np.ndarray:
    """An 8-bit BGR copy of a grey, BGR or BGRA image of any depth (floats are taken as 0 to 1)."""
    picture = np.asarray(image)
    if picture.ndim == 2:
        picture = picture[:, :, None]
    if picture.ndim != 3 or picture.shape[2] not in (1, 3, 4) or picture.shape[0] < 1 or picture.shape[1] < 1:
        raise ValueError(f"an image is (H, W), (H, W, 3) or (H, W, 4), not shape {picture.shape}")
    if picture.dtype == np.uint8:
        pass
    elif picture.dtype == np.uint16:
        picture = (picture >> 8).astype(np.uint8)
    elif np.issubdtype(picture.dtype, np.floating):
        picture = np.clip(np.nan_to_num(picture) * 255 + 0.5, 0, 255).astype(np.uint8)
    else:
        raise ValueError(f"an image of {picture.dtype} values: use uint8, uint16 or floats from 0 to 1")
    if picture.shape[2] == 1:
        return cv2.cvtColor(picture, cv2.COLOR_GRAY2BGR)
    if picture.shape[2] == 4:
        return cv2.cvtColor(picture, cv2.COLOR_BGRA2BGR)
    return picture.copy()


def side_by_side(images, gap: int = 8) -> np.ndarray:
    """The images in a row, top-aligned on white, ``gap`` px apart (grey and BGR mixed)."""
    pictures = [_bgr(image) for image in images]
    if not pictures:
        raise ValueError("side_by_side needs at least one image")
    height = max(p.shape[0] for p in pictures)
    width = sum(p.shape[1] for p in pictures) + gap * (len(pictures) - 1)
    canvas = np.full((height, width, 3), BACKGROUND, np.uint8)
    x = 0
    for picture in pictures:
        canvas[: picture.shape[0], x:x + picture.shape[1]] = picture
        x += picture.shape[1] + gap
    return canvas


def png_bytes(image) -> bytes:
    """``image`` encoded as PNG (8-bit BGR/grey, or 16-bit when given uint16)."""
    picture = np.asarray(image)
    if picture.dtype != np.uint16:
        picture = _bgr(picture)
    ok, encoded = cv2.imencode(".png", picture)
    if not ok:
        raise ValueError("OpenCV could not encode the image as PNG")
    return encoded.tobytes()


def write_png(path, image) -> None:
    """Write ``image`` as a PNG at ``path`` so that an existing file is only replaced by a
    complete new one (``files.write_bytes_atomic``)."""
    files.write_bytes_atomic(path, png_bytes(image))
