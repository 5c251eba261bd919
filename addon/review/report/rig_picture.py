"""The report's picture of a rig, without Blender: the IMU, each camera with its OpenCV axes and
its true field-of-view cone (from its own camera model, through ``lenses.field_of_view``), the
output frame and their labels, seen from behind, beside and above the first camera.

``layout`` says what the picture holds (bars, cones and labels in world coordinates) and from
where it is seen (``three_quarter_view``, framed by ``framing``); ``draw`` draws it with OpenCV
(orthographic, in painter's order, anti-aliased). Blender's Workbench picture
(``blender/report.py``) renders the same layout, so the two show the same thing from the same
place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ...geometry.transforms import invert_rigid
from ...lenses import camera_models, field_of_view

#: what a bar is: one of a frame's axes (X, Y, Z), or a cone's rim or one of its rays
AXES = ("x", "y", "z")
CONE_KINDS = ("rim", "ray")
#: BGR (OpenCV's order): X red, Y green, Z blue, the cones steel blue
COLOURS = {"x": (40, 40, 215), "y": (40, 150, 30), "z": (225, 80, 30), "rim": (170, 105, 35), "ray": (170, 105, 35)}
CONE_FILL = (200, 140, 60)
INK = (30, 30, 30)
BACKGROUND = (246, 248, 248)
#: the picture's frame around what it shows: a fifth more than the drawn points span
MARGIN = 1.2
#: bits of sub-pixel precision of OpenCV's drawing
_SHIFT = 4


@dataclass(frozen=True)
class Bar:
    """A straight bar from ``start`` to ``end`` (world points) of ``radius``; ``kind`` says its
    colour (``AXES``, ``CONE_KINDS``)."""

    start: np.ndarray
    end: np.ndarray
    radius: float
    kind: str


@dataclass(frozen=True)
class Label:
    """``text`` whose baseline is centred on ``position`` (a world point), ``size`` its font's
    size in world units, facing the viewer."""

    text: str
    position: np.ndarray
    size: float


@dataclass(frozen=True)
class Cone:
    """A camera's field of view: triangles from its centre ``apex`` to each pair of neighbours of
    the loop ``rim`` (world points)."""

    apex: np.ndarray
    rim: np.ndarray


@dataclass(frozen=True)
class PicturedCamera:
    """A camera of the picture: ``pose`` maps its OpenCV frame (X right, Y down, Z forward) to the
    world; ``path`` names it in errors."""

    name: str
    pose: np.ndarray
    model: camera_models.CameraModel
    path: str = ""


@dataclass(frozen=True)
class RigLayout:
    """What the picture holds and from where it is seen: ``view``'s columns are the view's right,
    up and the direction towards the viewer; ``drawn`` are the points the picture frames."""

    bars: tuple[Bar, ...]
    cones: tuple[Cone, ...]
    labels: tuple[Label, ...]
    drawn: np.ndarray
    centre: np.ndarray
    extent: float
    view: np.ndarray
    margin: float = MARGIN

    def frame(self, width: int, height: int) -> tuple[np.ndarray, float]:
        """``framing`` of this layout for a ``width`` x ``height`` picture."""
        return framing(self.drawn, self.centre, self.view, width, height, self.margin)

    def project(self, points, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """``(pixels, depth)`` of world ``points`` in the ``width`` x ``height`` picture: OpenCV
        pixels (the centre of pixel (0, 0) at (0, 0)) and the distance towards the viewer (larger
        is nearer), in world units."""
        middle, per_pixel = self.frame(width, height)
        seen = (np.atleast_2d(np.asarray(points, dtype=np.float64)) - middle) @ self.view
        pixels = np.column_stack([(width - 1) / 2.0 + seen[:, 0] / per_pixel,
                                  (height - 1) / 2.0 - seen[:, 1] / per_pixel])
        return pixels, seen[:, 2]


def _unit(vector) -> np.ndarray:
    vector = np.asarray(vector, dtype=np.float64)
    return vector / np.linalg.norm(vector)


def three_quarter_view(forward, up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A view from behind, beside and above a camera looking along ``forward`` with ``up`` up (world
    directions), with its up up: ``(view, view_direction, view_up)``; ``view``'s columns are the
    view's right, up and ``view_direction``, the direction towards the viewer."""
    forward, up = np.asarray(forward, dtype=np.float64), np.asarray(up, dtype=np.float64)
    side = np.cross(forward, up)
    view_direction = _unit(-forward * 0.9 + side * 0.7 + up * 0.8)
    view_up = _unit(up - view_direction * float(up @ view_direction))
    view = np.column_stack([np.cross(view_up, view_direction), view_up, view_direction])
    return view, view_direction, view_up


def framing(drawn, centre, view, width: int, height: int, margin: float = MARGIN) -> tuple[np.ndarray, float]:
    """``(middle, per_pixel)``: the world point at the picture's centre and the world length of one
    pixel, for an orthographic picture from ``view`` (``three_quarter_view``) that frames the
    points ``drawn`` with ``margin`` (1.2: a fifth more than they span either way)."""
    view = np.asarray(view, dtype=np.float64)
    centre = np.asarray(centre, dtype=np.float64)
    flat = (np.asarray(drawn, dtype=np.float64).reshape(-1, 3) - centre) @ view
    low, high = flat[:, :2].min(axis=0), flat[:, :2].max(axis=0)
    middle = centre + view @ np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, 0.0])
    per_pixel = margin * max((high[0] - low[0]) / width, (high[1] - low[1]) / height, 1e-6 / max(width, height))
    return middle, float(per_pixel)


def _axes(bars: list, pose: np.ndarray, size: float, radius: float) -> list[np.ndarray]:
    origin = pose[:3, 3]
    tips = []
    for column, kind in enumerate(AXES):
        tip = origin + _unit(pose[:3, column]) * size
        bars.append(Bar(origin, tip, radius, kind))
        tips.append(tip)
    return tips


def layout(imu: np.ndarray, cameras: Sequence[PicturedCamera], outputs: Sequence[np.ndarray] = (), *,
           min_extent: float = 0.03, cone_rays: int = 96) -> RigLayout:
    """The picture of a rig whose IMU frame maps to the world by ``imu`` (4x4), with ``cameras``
    and output frames ``outputs`` (output frame to world, 4x4), in any world unit (``min_extent``:
    the smallest extent the picture gives the rig, 3 cm in metres). The view looks at the first
    camera as ``three_quarter_view`` (with none, at the IMU's -Z with its Y up)."""
    imu = np.asarray(imu, dtype=np.float64)
    outputs = [np.asarray(o, dtype=np.float64) for o in outputs]
    poses = [np.asarray(c.pose, dtype=np.float64) for c in cameras]
    points = np.array([imu[:3, 3]] + [p[:3, 3] for p in poses] + [o[:3, 3] for o in outputs])
    centre = points.mean(axis=0)
    extent = max(float(np.linalg.norm(points - centre, axis=1).max()), float(min_extent))
    size, thickness = extent * 0.5, extent * 0.012
    if poses:  # the OpenCV camera looks along its Z, its up is -Y
        view, _direction, view_up = three_quarter_view(poses[0][:3, 2], -poses[0][:3, 1])
    else:
        view, _direction, view_up = three_quarter_view(-imu[:3, 2], imu[:3, 1])
    right = view[:, 0]
    bars: list[Bar] = []
    cones, labels, drawn = [], [], list(points)
    for camera, pose in zip(cameras, poses):
        _pixels, rays = field_of_view.outline(camera.model, cone_rays, camera.path or camera.name)
        apex = pose[:3, 3]
        rim = apex + (rays * size * 1.6) @ pose[:3, :3].T
        cones.append(Cone(apex, rim))
        # a ray every twelfth of the loop, and each ray where the cone's side turns from facing the
        # viewer to facing away (its outline as seen; the picture is orthographic)
        every = max(1, len(rim) // 12)
        facing = np.cross(rim - apex, np.roll(rim, -1, axis=0) - apex) @ view[:, 2] > 0
        outline = facing != np.roll(facing, 1)
        for i in range(len(rim)):
            bars.append(Bar(rim[i], rim[(i + 1) % len(rim)], thickness * 0.5, "rim"))
            if i % every == 0 or outline[i]:
                bars.append(Bar(apex, rim[i], thickness * 0.3, "ray"))
        drawn += list(rim[::4])
        drawn += _axes(bars, pose, size * 0.6, thickness)
        labels.append(Label(camera.name, apex + view_up * size * 0.25, size * 0.3))
    for name, pose, scale in [("imu", imu, 0.8)] + [("output", o, 1.0) for o in outputs]:
        drawn += _axes(bars, pose, size * scale, thickness * 1.4)
        below = -0.4 if name == "imu" else 0.25  # the output frame often sits near the IMU: labels apart
        labels.append(Label(name, pose[:3, 3] + view_up * size * below - right * size * 0.3, size * 0.3))
    return RigLayout(tuple(bars), tuple(cones), tuple(labels), np.array(drawn), centre, extent, view)


def calibration_layout(calibration, cone_rays: int = 96) -> RigLayout:
    """``layout`` of a calibration, in metres in its IMU frame: ``cam0``, ``cam1``, ... at
    ``imuToCamera``'s inverse, the output frame at ``imuToOutput``'s."""
    cameras = [PicturedCamera(f"cam{index}", invert_rigid(camera.imu_to_camera_matrix),
                              camera_models.camera_model_from_json(camera.to_json(), f"cameras[{index}]"),
                              f"cameras[{index}]")
               for index, camera in enumerate(calibration.cameras)]
    outputs = [] if calibration.imu_to_output is None else [invert_rigid(calibration.imu_to_output_matrix)]
    return layout(np.eye(4), cameras, outputs, cone_rays=cone_rays)


def _fixed(pixels: np.ndarray) -> np.ndarray:
    """Pixels as OpenCV's fixed-point drawing coordinates (``_SHIFT`` bits), kept in int32."""
    return np.clip(np.round(pixels * (1 << _SHIFT)), -(1 << 26), 1 << 26).astype(np.int32)


def _darker(colour: tuple, factor: float = 0.55) -> tuple:
    return tuple(int(round(c * factor)) for c in colour)


def _free_row(left: int, bottom: int, text_w: int, text_h: int, base: int, rows: int,
              placed: Sequence[tuple[int, int, int, int]], pad: int) -> int:
    """The baseline nearest ``bottom`` (half a line at a time, up first) at which a text box from
    ``left`` stays in the picture's ``rows`` and clear of the boxes ``placed``."""
    def inside(b: int) -> int:
        return min(max(b, text_h + pad), rows - base - pad)

    def clear(b: int) -> bool:
        return all(left + text_w + pad <= l or r + pad <= left or b + base + pad <= t or bt + pad <= b - text_h
                   for l, t, r, bt in placed)

    step = max(1, (text_h + base) // 2)
    for k in range(13):
        for b in ((bottom,) if k == 0 else (bottom - k * step, bottom + k * step)):
            if clear(inside(b)):
                return inside(b)
    return inside(bottom)


def draw(drawing: RigLayout, width: int = 640, height: int = 400, *, supersample: int = 2) -> np.ndarray:
    """``drawing`` as a BGR uint8 image of ``width`` x ``height``: the cones filled translucent,
    then every bar from the farthest to the nearest (axes with a dark edge, so the nearer one
    reads in front), then the labels with a halo; drawn ``supersample`` times larger and
    shrunk."""
    import cv2

    s = int(supersample)
    big_w, big_h = width * s, height * s
    _middle, per_pixel = drawing.frame(width, height)
    canvas = np.full((big_h, big_w, 3), BACKGROUND, np.uint8)

    def to_canvas(points) -> tuple[np.ndarray, np.ndarray]:
        pixels, depth = drawing.project(points, width, height)
        return (pixels + 0.5) * s - 0.5, depth

    def pixels_of(length: float, least: float = 1.0) -> int:
        return max(int(round(length / per_pixel * s)), int(round(least * s)), 1)

    # the cones' faces, each cone's two sides (towards and away from the viewer) as one tint each
    order = sorted(range(len(drawing.cones)), key=lambda i: to_canvas(drawing.cones[i].apex)[1][0])
    tint = np.full_like(canvas, CONE_FILL)
    for index in order:
        cone = drawing.cones[index]
        pixels, _depth = to_canvas(np.vstack([cone.apex, cone.rim]))
        apex, rim = pixels[0], pixels[1:]
        nxt = np.roll(rim, -1, axis=0)
        turn = (rim[:, 0] - apex[0]) * (nxt[:, 1] - apex[1]) - (rim[:, 1] - apex[1]) * (nxt[:, 0] - apex[0])
        for side in (turn > 0, turn <= 0):
            if not side.any():
                continue
            mask = np.zeros((big_h, big_w), np.uint8)
            triangles = np.stack([np.broadcast_to(apex, rim[side].shape), rim[side], nxt[side]], axis=1)
            cv2.fillPoly(mask, list(_fixed(triangles)), 255, cv2.LINE_8, _SHIFT)
            blended = cv2.addWeighted(canvas, 0.86, tint, 0.14, 0.0)
            np.copyto(canvas, blended, where=mask[:, :, None].astype(bool))
    # the bars, farthest first
    bars = drawing.bars
    ends, depth = to_canvas(np.array([p for bar in bars for p in (bar.start, bar.end)]))
    ends, depth = _fixed(ends).reshape(-1, 2, 2), depth.reshape(-1, 2).mean(axis=1)
    for index in sorted(range(len(bars)), key=lambda i: depth[i]):
        bar = bars[index]
        a, b = tuple(int(v) for v in ends[index, 0]), tuple(int(v) for v in ends[index, 1])
        colour = COLOURS[bar.kind]
        if bar.kind in AXES:
            width_px = pixels_of(2 * bar.radius, 2.0)
            cv2.line(canvas, a, b, _darker(colour), width_px + 2 * s, cv2.LINE_AA, _SHIFT)
            cv2.line(canvas, a, b, colour, width_px, cv2.LINE_AA, _SHIFT)
        else:
            cv2.line(canvas, a, b, colour, pixels_of(2 * bar.radius, 1.0 if bar.kind == "rim" else 0.5),
                     cv2.LINE_AA, _SHIFT)
    # the origins: a dot where each frame's axes meet
    origins = {}
    for index, bar in enumerate(bars):
        if bar.kind in AXES:
            origins.setdefault(tuple(bar.start), (ends[index, 0], bar.radius))
    for point, radius in origins.values():
        centre = tuple(int(v) for v in point)
        r = pixels_of(1.8 * radius, 1.5) << _SHIFT
        cv2.circle(canvas, centre, r, INK, -1, cv2.LINE_AA, _SHIFT)
    # the labels, over everything, each with a halo of the background, none over another
    font = cv2.FONT_HERSHEY_DUPLEX
    cap = cv2.getTextSize("H", font, 1.0, 1)[0][1]
    placed: list[tuple[int, int, int, int]] = []
    for label in drawing.labels:
        (x, y), = to_canvas(label.position)[0]
        em = label.size / per_pixel * s
        scale = max(0.62 * em, 9.0 * s) / cap
        stroke = max(s, int(round(scale * cap / 14)))
        (text_w, text_h), base = cv2.getTextSize(label.text, font, scale, stroke)
        left = int(round(min(max(x - text_w / 2, 2 * s), big_w - text_w - 2 * s)))
        bottom = _free_row(left, int(round(y)), text_w, text_h, base, big_h, placed, 2 * s)
        placed.append((left, bottom - text_h, left + text_w, bottom + base))
        cv2.putText(canvas, label.text, (left, bottom), font, scale, BACKGROUND, stroke + 3 * s, cv2.LINE_AA)
        cv2.putText(canvas, label.text, (left, bottom), font, scale, INK, stroke, cv2.LINE_AA)
    if s == 1:
        return canvas
    return cv2.resize(canvas, (width, height), interpolation=cv2.INTER_AREA)


def rig_picture(calibration, width: int = 640, height: int = 400, cone_rays: int = 96) -> np.ndarray:
    """The picture of ``calibration``'s rig as a BGR uint8 image of ``width`` x ``height`` (what
    ``blender.report.rig_picture_of`` renders with Workbench)."""
    return draw(calibration_layout(calibration, cone_rays), width, height)
