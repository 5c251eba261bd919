"""Distortion previews, the maths: an ideal render camera and the remap to the distorted image.

A Blender camera cannot show lens distortion, so a preview is made in two steps:

1. render *ideal* views at the calibrated camera's pose, whose direction-to-pixel maps are
   known exactly (an ``IdealLayout``): one perspective camera or Cycles panorama (equidistant
   fisheye, equirectangular, or the polynomial fisheye fitted to the lens), or, for a
   rasteriser, perspective views on tiles of the image;
2. for each pixel ``p`` of the calibrated image, ``ray = model.unproject(p)`` and sample the view
   serving ``p`` where that ray landed (bicubic). Pixels without a ray get a fill colour.

Every ideal camera here maps a unit ray ``(X, Y, Z)`` of the OpenCV camera frame (X right, Y
down, Z forward) to OpenCV pixel centres (rows top to bottom) as ``pixel = f * g(ray) + (cx, cy)``:

* ``PERSP``: ``g = (X / Z, Y / Z)``, the pinhole of ``intrinsics.pinhole_to_blender`` with square
  pixels.
* ``FISHEYE_EQUIDISTANT``: ``g = theta * (X, Y) / rho`` with ``rho = |(X, Y)|`` and
  ``theta = atan2(rho, Z)``; the image is N x N, ``f = N / fisheye_fov``, ``cx = cy = (N - 1) / 2``.
  Cycles (``direction_to_fisheye_equidistant``) works in a frame with x forward; Blender's
  camera-to-panorama rotation makes its ``u`` grow with the camera's X and its ``v`` with the
  camera's up (OpenCV -Y), both over [0, 1] across the whole image, the circle inscribed in it.
  With rows counted from the top and pixel centres at ``(i + 0.5) / N`` that is the formula above
  (checked against renders in tests/synthetic/test_preview.py).
* ``EQUIRECTANGULAR``: ``g = (atan2(X, Z), asin(Y))``, longitude to the right and latitude
  downwards; Cycles spreads ``[longitude_min, longitude_max]`` over the width (left to right) and
  ``[latitude_min, latitude_max]`` over the height (bottom to top), so ``f = W / (lon_max -
  lon_min) = H / (lat_max - lat_min)``, ``cx = -f lon_min - 0.5``, ``cy = f lat_max - 0.5``. Its
  poles are the camera's up and down, so it suits wide images that stay clear of them.
* ``FISHEYE_LENS_POLYNOMIAL``: ``g = rho(theta) * (X, Y) / |(X, Y)|`` where ``rho`` inverts
  ``theta = p1 rho + p2 rho^2 + p3 rho^3 + p4 rho^4``, fitted to the lens' own angle-to-radius
  profile, so about one ideal pixel per output pixel everywhere. Cycles
  (``fisheye_lens_polynomial_to_direction``) takes ``theta = -(k0 + k1 r + ... + k4 r^4)`` with
  ``r`` in millimetres on the sensor, from the image centre, so ``k_i = -p_i (W / (sensor f))^i``;
  its orientation is the equidistant fisheye's. Centred on the optical axis, cropped.
* Tiles: a perspective view per block of the image, looking along the block's mean ray
  (``rotation``), each with its own focal.

A fisheye is centred on the optical axis, so only the window the image needs is rendered:
Blender's border, cropped (``crop``); remap tables point into the crop.

Sharpness: the ideal camera's focal ``f`` is chosen so that, everywhere in the calibrated image,
one output pixel step covers at least ``supersample`` ideal pixels in every direction (the
smallest singular value of the Jacobian of ``p -> f * g(unproject(p))``). Of the candidates that
can see every ray the image needs, the layout that renders the fewest pixels is rendered.

No bpy here; ``distort`` uses OpenCV's ``cv2.remap``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..lenses.camera_models import CameraModel, camera_model_from_json
from ..errors import CalibrationError
from ..lenses.intrinsics import Pinhole, pinhole_to_blender

PERSPECTIVE = "PERSP"
FISHEYE = "FISHEYE_EQUIDISTANT"
EQUIRECTANGULAR = "EQUIRECTANGULAR"
#: perspective views, each serving a tile of the image (for rasterisers, which have no
#: panoramic cameras: Workbench, EEVEE), each only as large and as dense as its tile needs
TILES = "TILES"
#: Cycles' polynomial fisheye, fitted to the lens' own radial profile: about one ideal pixel per
#: output pixel everywhere, so the cheapest render of a radially symmetric lens
POLYNOMIAL = "FISHEYE_LENS_POLYNOMIAL"
ALL_KINDS = (PERSPECTIVE, EQUIRECTANGULAR, FISHEYE, POLYNOMIAL, TILES)
#: the sensor width of a polynomial ideal camera (any: its coefficients are scaled to it)
POLYNOMIAL_SENSOR_MM = 36.0
IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

#: ideal pixels kept around the needed region, for the bilinear lookup and Cycles' pixel filter
MARGIN_PX = 3
#: a perspective ideal camera only for rays up to this angle from its axis (beyond it its
#: pixels spread as 1 / cos^2 and a panorama is cheaper anyway)
MAX_PERSPECTIVE_ANGLE = math.radians(80.0)
#: the largest ideal render (pixels), and per side (cv2.remap takes sources below 32767)
DEFAULT_MAX_PIXELS = 25_000_000
MAX_SIDE = 32_000
#: grid over the calibrated image for the sharpness estimate (per side, at most)
_JACOBIAN_GRID = 97
_STEP_PX = 0.25


@dataclass(frozen=True)
class IdealCamera:
    """The camera rendered before the remap: ``pixel = focal * g(ray) + (cx, cy)``.

    ``density`` is what was achieved: the fewest ideal pixels per output pixel step anywhere in
    the calibrated image (``supersample``, unless the ``max_pixels`` budget capped it).
    """

    kind: str
    width: int
    height: int
    focal: float
    cx: float
    cy: float
    density: float
    fov: float = 0.0  # fisheye: fisheye_fov
    longitude: tuple[float, float] = (0.0, 0.0)  # equirectangular: (min, max)
    latitude: tuple[float, float] = (0.0, 0.0)
    #: ``view_from_camera``, row by row: a ray of the calibrated camera's OpenCV frame in this
    #: view's OpenCV frame (a tile's view looks another way); identity for a single view
    rotation: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    #: (x0, y0, x1, y1): only these columns and rows (from the top) are rendered (Blender's
    #: border, cropped); None: the whole image
    crop: tuple[int, int, int, int] | None = None
    #: what this view is, for progress reports ("front", "left", ...)
    name: str = ""
    #: polynomial fisheye: theta = p1 rho + p2 rho^2 + p3 rho^3 + p4 rho^4, rho the radius in
    #: units of ``focal`` pixels from the centre (cx, cy)
    poly: tuple[float, ...] = ()
    #: a view of several: the block (u0, v0, u1, v1) of calibrated pixels it serves
    serves: tuple[int, int, int, int] | None = None

    @property
    def view_from_camera(self) -> np.ndarray:
        return np.asarray(self.rotation, dtype=np.float64).reshape(3, 3)

    @property
    def window(self) -> tuple[int, int, int, int]:
        """The rendered window (x0, y0, x1, y1) of the full ideal image."""
        return self.crop if self.crop is not None else (0, 0, self.width, self.height)

    @property
    def rendered_size(self) -> tuple[int, int]:
        x0, y0, x1, y1 = self.window
        return x1 - x0, y1 - y0

    @property
    def rendered_pixels(self) -> int:
        width, height = self.rendered_size
        return width * height

    def project(self, rays) -> np.ndarray:
        """(N, 3) rays in the OpenCV camera frame -> (N, 2) pixels of the full ideal image (not
        of its crop); NaN where this camera does not see the ray."""
        rays = np.asarray(rays, dtype=np.float64).reshape(-1, 3)
        if self.rotation != IDENTITY:
            rays = rays @ self.view_from_camera.T
        return _g(self.kind, rays, self.poly) * self.focal + np.array([self.cx, self.cy])

    def blender_rotation(self) -> np.ndarray:
        """The view's orientation in the calibrated Blender camera's own axes (-Z forward, Y
        up): ``camera_obj.matrix_world @ this`` is the view's camera object. (OpenCV and Blender
        camera axes differ by diag(1, -1, -1), which is its own inverse.)"""
        flip = np.diag([1.0, -1.0, -1.0])
        return flip @ self.view_from_camera.T @ flip

    def blender_border(self) -> dict | None:
        """The render border for ``crop`` (Blender counts rows from the bottom, in fractions
        that it truncates to pixels: half a pixel in, so that rounding cannot move an edge)."""
        if self.crop is None:
            return None
        x0, y0, x1, y1 = self.crop
        return {"border_min_x": (x0 + 0.5) / self.width, "border_max_x": min(1.0, (x1 + 0.5) / self.width),
                "border_min_y": (self.height - y1 + 0.5) / self.height,
                "border_max_y": min(1.0, (self.height - y0 + 0.5) / self.height)}

    def blender_settings(self) -> dict:
        """What to set on a Blender camera (``data``) and the render (``resolution_x`` ...)."""
        data: dict = {}
        if self.kind == PERSPECTIVE:
            settings = pinhole_to_blender(Pinhole(self.width, self.height, self.focal, self.focal, self.cx, self.cy))
            data = {
                "type": "PERSP",
                "lens_unit": "MILLIMETERS",
                "sensor_fit": settings.sensor_fit,
                "sensor_width": settings.sensor_width,
                "lens": settings.lens,
                "shift_x": settings.shift_x,
                "shift_y": settings.shift_y,
            }
        elif self.kind == FISHEYE:
            data = {"type": "PANO", "panorama_type": FISHEYE, "fisheye_fov": self.fov, "shift_x": 0.0, "shift_y": 0.0}
        elif self.kind == POLYNOMIAL:
            # Cycles: theta = -(k0 + k1 r + ... + k4 r^4), r in millimetres on a sensor of this width
            # (horizontal fit: sensor_width / width millimetres per pixel both ways)
            mm_to_rho = self.width / (POLYNOMIAL_SENSOR_MM * self.focal)
            data = {"type": "PANO", "panorama_type": POLYNOMIAL, "sensor_fit": "HORIZONTAL",
                    "sensor_width": POLYNOMIAL_SENSOR_MM, "fisheye_fov": 2.0 * math.pi, "shift_x": 0.0, "shift_y": 0.0,
                    "fisheye_polynomial_k0": 0.0}
            for k, p in enumerate(self.poly, 1):
                data[f"fisheye_polynomial_k{k}"] = -p * mm_to_rho ** k
        else:
            data = {
                "type": "PANO",
                "panorama_type": EQUIRECTANGULAR,
                "longitude_min": self.longitude[0],
                "longitude_max": self.longitude[1],
                "latitude_min": self.latitude[0],
                "latitude_max": self.latitude[1],
                "shift_x": 0.0,
                "shift_y": 0.0,
            }
        return {"data": data, "resolution": (self.width, self.height)}

    def short(self) -> str:
        """What it is in a few words, for progress: "tile 1,2 perspective 420x300"."""
        return " ".join(t for t in (self.name, self.describe_kind(), f"{self.width}x{self.height}") if t)

    def describe_kind(self) -> str:
        return {PERSPECTIVE: "perspective", FISHEYE: "equidistant fisheye", EQUIRECTANGULAR: "equirectangular",
                POLYNOMIAL: "polynomial fisheye"}[self.kind]

    def describe(self) -> str:
        what = {PERSPECTIVE: "perspective", FISHEYE: "equidistant fisheye", EQUIRECTANGULAR: "equirectangular",
                POLYNOMIAL: "polynomial fisheye"}[self.kind]
        extra = ""
        if self.kind == FISHEYE:
            extra = f", {math.degrees(self.fov):.1f} deg"
        elif self.kind == EQUIRECTANGULAR:
            extra = (f", longitude {math.degrees(self.longitude[0]):.1f}..{math.degrees(self.longitude[1]):.1f} deg,"
                     f" latitude {math.degrees(self.latitude[0]):.1f}..{math.degrees(self.latitude[1]):.1f} deg")
        if self.crop is not None:
            extra += f", {self.rendered_size[0]}x{self.rendered_size[1]} of it rendered"
        name = f"{self.name} " if self.name else ""
        return f"{name}{what} {self.width}x{self.height}{extra}, {self.density:.2f} px per output px"


def _poly_inverse(poly, theta: np.ndarray) -> np.ndarray:
    """rho with sum(p_k rho^k) = theta (Newton; the polynomial rises over the range used)."""
    p = np.asarray(poly, dtype=np.float64)
    rho = theta / p[0]
    for _ in range(30):
        value = ((((p[3] * rho + p[2]) * rho + p[1]) * rho + p[0]) * rho) - theta
        slope = ((4 * p[3] * rho + 3 * p[2]) * rho + 2 * p[1]) * rho + p[0]
        step = value / slope
        rho = rho - step
        if not np.nanmax(np.abs(step), initial=0.0) > 1e-14:
            break
    residual = sum(c * rho ** (k + 1) for k, c in enumerate(p)) - theta
    return np.where(np.abs(residual) < 1e-10, rho, np.nan)


def _g(kind: str, rays: np.ndarray, poly=()) -> np.ndarray:
    """The ideal camera's map before its focal and centre (see the module docstring)."""
    x, y, z = rays[:, 0], rays[:, 1], rays[:, 2]
    out = np.empty((rays.shape[0], 2))
    with np.errstate(all="ignore"):
        if kind == POLYNOMIAL:
            rho = np.hypot(x, y)
            theta = np.arctan2(rho, z)
            radius = _poly_inverse(poly, theta)
            k = np.where(rho > 1e-12, radius / np.where(rho > 1e-12, rho, 1.0), 1.0 / (poly[0] * np.where(z > 0, z, 1.0)))
            out[:, 0] = k * x
            out[:, 1] = k * y
        elif kind == PERSPECTIVE:
            ok = z > 0
            out[:, 0] = x / z
            out[:, 1] = y / z
            out[~ok] = np.nan
        elif kind == FISHEYE:
            rho = np.hypot(x, y)
            theta = np.arctan2(rho, z)
            # theta / rho -> 1 / z on the axis
            k = np.where(rho > 1e-12, theta / np.where(rho > 1e-12, rho, 1.0), 1.0 / np.where(z > 0, z, 1.0))
            out[:, 0] = k * x
            out[:, 1] = k * y
        else:
            norm = np.sqrt(x * x + y * y + z * z)
            out[:, 0] = np.arctan2(x, z)
            out[:, 1] = np.arcsin(np.clip(y / norm, -1.0, 1.0))
    return out


# --------------------------------------------------------------------------------------------
# the calibrated camera


def scaled_camera(camera: dict, scale: float) -> dict:
    """A ``cameras[]`` entry for the same lens imaged at ``scale`` times the resolution.

    The image edges stay the image edges: ``u' + 0.5 = (u + 0.5) * W' / W`` (pixel centres at
    integers, edges at -0.5), so ``fx' = fx W'/W`` and ``cx' = (cx + 0.5) W'/W - 0.5``; the
    distortion coefficients live on normalised coordinates and do not change.
    """
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise CalibrationError(f"preview scale must be a positive number, got {scale!r}")
    out = dict(camera)
    if scale == 1.0:
        return out
    width, height = int(camera["imageWidth"]), int(camera["imageHeight"])
    new_width, new_height = max(1, round(width * scale)), max(1, round(height * scale))
    sx, sy = new_width / width, new_height / height
    out["imageWidth"], out["imageHeight"] = new_width, new_height
    out["focalLengthX"] = float(camera["focalLengthX"]) * sx
    out["focalLengthY"] = float(camera["focalLengthY"]) * sy
    out["principalPointX"] = (float(camera["principalPointX"]) + 0.5) * sx - 0.5
    out["principalPointY"] = (float(camera["principalPointY"]) + 0.5) * sy - 0.5
    if camera.get("model") == "omnidir":
        coefficients = list(camera["distortionCoefficients"])
        coefficients[2] = float(coefficients[2]) * sx  # the skew s of u = fx x + s y + cx
        out["distortionCoefficients"] = coefficients
    return out


def preview_model(camera: dict, scale: float = 1.0, path: str = "") -> CameraModel:
    """The camera model of a ``cameras[]`` entry at the preview's resolution."""
    return camera_model_from_json(scaled_camera(camera, scale), path)


@dataclass
class _Rays:
    """Rays of the calibrated image: every pixel centre, the image border, and a grid with
    neighbours for the sharpness estimate."""

    pixels: np.ndarray  # (H*W, 3) rays of the pixel centres, row by row
    border: np.ndarray  # (M, 3) rays of the image border (edges at -0.5, W - 0.5)
    grid: np.ndarray  # (G, 3) rays of a grid over the image
    grid_du: np.ndarray  # (G, 3) rays a step to the right
    grid_dv: np.ndarray  # (G, 3) rays a step down
    needed: np.ndarray = field(init=False)  # every ray the ideal render must see

    def __post_init__(self):
        both = np.concatenate([self.pixels, self.border, self.grid, self.grid_du, self.grid_dv])
        self.needed = both[np.isfinite(both[:, 0])]


def _image_rays(model: CameraModel) -> _Rays:
    w, h = model.width, model.height
    edge_u = np.linspace(-0.5, w - 0.5, 4 * w + 1)
    edge_v = np.linspace(-0.5, h - 0.5, 4 * h + 1)
    border = np.concatenate([
        np.column_stack([edge_u, np.full_like(edge_u, -0.5)]),
        np.column_stack([edge_u, np.full_like(edge_u, h - 0.5)]),
        np.column_stack([np.full_like(edge_v, -0.5), edge_v]),
        np.column_stack([np.full_like(edge_v, w - 0.5), edge_v]),
    ])
    gu = np.linspace(-0.5, w - 0.5, min(_JACOBIAN_GRID, w + 1))
    gv = np.linspace(-0.5, h - 0.5, min(_JACOBIAN_GRID, h + 1))
    grid = np.stack(np.meshgrid(gu, gv), axis=-1).reshape(-1, 2)
    step = np.array([_STEP_PX, 0.0])
    return _Rays(
        model.unproject(model.pixel_grid()),
        model.unproject(border),
        model.unproject(grid),
        model.unproject(grid + step),
        model.unproject(grid + step[::-1]),
    )


def _smallest_stretch(kind: str, rays: _Rays, poly=()) -> float:
    """min over the image of the smallest singular value of d g(unproject(p)) / d p."""
    g0, gu, gv = _g(kind, rays.grid, poly), _g(kind, rays.grid_du, poly), _g(kind, rays.grid_dv, poly)
    a, c = (gu - g0).T / _STEP_PX  # first column of the Jacobian: (dgx/du, dgy/du)
    b, d = (gv - g0).T / _STEP_PX
    if kind == EQUIRECTANGULAR:  # a step across the longitude seam is not a stretch
        a = np.where(np.abs(a) > 1.0, np.nan, a)
        b = np.where(np.abs(b) > 1.0, np.nan, b)
    # singular values of [[a, b], [c, d]]: sqrt of the eigenvalues of J^T J
    p = a * a + c * c
    q = b * b + d * d
    r = a * b + c * d
    smallest = np.sqrt(np.maximum(0.0, 0.5 * (p + q) - np.sqrt(0.25 * (p - q) ** 2 + r * r)))
    smallest = smallest[np.isfinite(smallest) & (smallest > 0)]
    if smallest.size == 0:
        raise CalibrationError("the camera model gives no rays over its image: nothing to preview")
    return float(smallest.min())


def _fit_polynomial(model: CameraModel, rays: _Rays) -> tuple[float, ...] | None:
    """theta = sum(p_k rho^k), k = 1..4, fitted to the lens: rho the pixel's distance from the
    principal point in units of fx (y in units of fy). None when the fit does not rise over the
    image (then another ideal camera does it)."""
    pixels = model.pixel_grid()
    step = max(1, pixels.shape[0] // 20000)
    pixels, r = pixels[::step], rays.pixels[::step]
    ok = np.isfinite(r[:, 0])
    if ok.sum() < 8:
        return None
    rho = np.hypot((pixels[ok, 0] - model.cx) / model.fx, (pixels[ok, 1] - model.cy) / model.fy)
    theta = np.arctan2(np.hypot(r[ok, 0], r[ok, 1]), r[ok, 2])
    poly, *_ = np.linalg.lstsq(np.column_stack([rho ** k for k in range(1, 5)]), theta, rcond=None)
    needed = rays.needed
    theta_max = float(np.arctan2(np.hypot(needed[:, 0], needed[:, 1]), needed[:, 2]).max())
    if poly[0] <= 0 or theta_max >= 0.999 * math.pi:
        return None
    # it must rise from the axis to beyond the widest ray (its inverse is used up to there)
    span = np.linspace(0.0, 2.0 * float(rho.max()) + 1e-9, 800)
    values = sum(c * span ** (k + 1) for k, c in enumerate(poly))
    slopes = sum((k + 1) * c * span ** k for k, c in enumerate(poly))
    beyond = np.flatnonzero(values >= theta_max * 1.02)
    if beyond.size == 0 or (slopes[: beyond[0] + 1] <= 0).any():
        return None
    return tuple(float(c) for c in poly)


def _polynomial_candidate(model: CameraModel, rays: _Rays, supersample: float, max_pixels: int) -> IdealCamera | None:
    poly = _fit_polynomial(model, rays)
    if poly is None:
        return None
    g = _g(POLYNOMIAL, rays.needed, poly)
    if not np.isfinite(g).all():
        return None
    stretch = _smallest_stretch(POLYNOMIAL, rays, poly)
    focal = supersample / stretch
    reach = np.abs(g).max(axis=0)
    while True:  # centred on the optical axis; only the window the image needs is rendered
        width, height = (2 * int(math.ceil(focal * v + MARGIN_PX + 1)) for v in reach)
        centre = np.array([(width - 1) / 2.0, (height - 1) / 2.0])
        px = g * focal + centre
        x0, y0 = (max(0, int(math.floor(v)) - MARGIN_PX) for v in px.min(axis=0))
        x1, y1 = (min(n, int(math.ceil(v)) + 1 + MARGIN_PX) for v, n in zip(px.max(axis=0), (width, height)))
        if (x1 - x0) * (y1 - y0) <= max_pixels and max(width, height) <= MAX_SIDE:
            break
        focal *= 0.9
    return IdealCamera(POLYNOMIAL, width, height, focal, centre[0], centre[1], focal * stretch,
                       crop=(x0, y0, x1, y1), poly=poly)


def _candidate(kind: str, rays: _Rays, supersample: float, max_pixels: int) -> IdealCamera | None:
    """The ideal camera of one kind for these rays, or None when it cannot see them all."""
    needed = rays.needed
    g = _g(kind, needed)
    if not np.isfinite(g).all():
        return None
    theta_max = float(np.arccos(np.clip(needed[:, 2] / np.linalg.norm(needed, axis=1), -1.0, 1.0)).max())
    if kind == PERSPECTIVE and theta_max >= MAX_PERSPECTIVE_ANGLE:
        return None
    if kind == FISHEYE and theta_max >= 0.999 * math.pi:
        return None
    if kind == EQUIRECTANGULAR and (g[:, 0] > 0.9 * math.pi).any() and (g[:, 0] < -0.9 * math.pi).any():
        return None  # the rays wrap around behind the camera: no longitude window holds them
    lo, hi = g.min(axis=0), g.max(axis=0)

    def size(f: float) -> tuple[int, int]:
        if kind == FISHEYE:  # the whole circle, centred
            side = 2 * math.ceil(f * theta_max + MARGIN_PX)
            return side, side
        w, h = np.ceil(f * (hi - lo) + 2 * MARGIN_PX)
        return int(w), int(h)

    stretch = _smallest_stretch(kind, rays)
    focal = supersample / stretch
    # over budget: a lower focal (``density`` says so) rather than a render that never ends
    while size(focal)[0] * size(focal)[1] > max_pixels or max(size(focal)) > MAX_SIDE:
        focal *= 0.9
    width, height = size(focal)
    if kind == FISHEYE:
        fov = min(width / focal, 2.0 * math.pi)
        focal = width / fov  # Cycles' equidistant fisheye: side = fov * f
        centre = (width - 1) / 2.0
        # the circle is centred; only the window the image needs is rendered
        px = g * focal + centre
        x0, y0 = (max(0, int(math.floor(v)) - MARGIN_PX) for v in px.min(axis=0))
        x1, y1 = (min(width, int(math.ceil(v)) + 1 + MARGIN_PX) for v in px.max(axis=0))
        crop = None if (x0, y0, x1, y1) == (0, 0, width, height) else (x0, y0, x1, y1)
        return IdealCamera(FISHEYE, width, height, focal, centre, centre, focal * stretch, fov=fov, crop=crop)
    # the needed window in the middle of the render
    gx0 = 0.5 * (lo[0] + hi[0]) - 0.5 * width / focal
    gy0 = 0.5 * (lo[1] + hi[1]) - 0.5 * height / focal
    if kind == PERSPECTIVE:
        return IdealCamera(PERSPECTIVE, width, height, focal, -focal * gx0 - 0.5, -focal * gy0 - 0.5, focal * stretch)
    longitude = (gx0, gx0 + width / focal)
    latitude = (-gy0 - height / focal, -gy0)  # latitude is -g_y
    if latitude[0] < -math.pi / 2 or latitude[1] > math.pi / 2 or longitude[0] < -math.pi or longitude[1] > math.pi:
        return None  # over a pole or round the back: the fisheye does it
    return IdealCamera(EQUIRECTANGULAR, width, height, focal, -focal * longitude[0] - 0.5, focal * latitude[1] - 0.5,
                       focal * stretch, longitude=longitude, latitude=latitude)


def choose_ideal_camera(model: CameraModel, supersample: float = 1.5, max_pixels: int = DEFAULT_MAX_PIXELS,
                        kinds=(PERSPECTIVE, EQUIRECTANGULAR, FISHEYE)) -> IdealCamera:
    """The cheapest ideal camera that sees every ray of ``model``'s image, ``supersample`` times
    as sharp as the calibrated image everywhere (see the module docstring)."""
    if not (math.isfinite(supersample) and supersample > 0):
        raise CalibrationError(f"supersample must be a positive number, got {supersample!r}")
    rays = _image_rays(model)
    if rays.needed.shape[0] == 0:
        raise CalibrationError("the camera model gives no rays over its image: nothing to preview")
    found = [c for c in (_polynomial_candidate(model, rays, supersample, max_pixels) if k == POLYNOMIAL
                         else _candidate(k, rays, supersample, max_pixels) for k in kinds) if c is not None]
    if not found:
        raise CalibrationError(f"no ideal camera ({', '.join(kinds)}) can see every ray of this image")
    return min(found, key=lambda c: (c.rendered_pixels, -c.density))


# --------------------------------------------------------------------------------------------
# the remap


@dataclass(frozen=True)
class RemapTable:
    """For ``cv2.remap``: where each calibrated pixel samples the ideal render."""

    map_x: np.ndarray  # (H, W) float32
    map_y: np.ndarray  # (H, W) float32
    valid: np.ndarray  # (H, W) bool: the pixel has a ray (else it gets the fill colour)


def remap_table(model: CameraModel, ideal: IdealCamera) -> RemapTable:
    """Where each calibrated pixel samples the ideal render (its rendered crop)."""
    rays = model.unproject(model.pixel_grid())
    return _view_table(model, ideal, rays, np.isfinite(rays[:, 0]))


def _view_table(model: CameraModel, ideal: IdealCamera, rays: np.ndarray, served: np.ndarray) -> RemapTable:
    h, w = model.height, model.width
    pixels = np.full((rays.shape[0], 2), -1.0)
    pixels[served] = ideal.project(rays[served]) - np.array(ideal.window[:2], dtype=np.float64)
    valid = served & np.isfinite(pixels).all(axis=1)
    pixels[~valid] = -1.0
    return RemapTable(
        pixels[:, 0].reshape(h, w).astype(np.float32),
        pixels[:, 1].reshape(h, w).astype(np.float32),
        valid.reshape(h, w),
    )


#: how the ideal render is sampled: bicubic keeps a preview at 1 ideal pixel per output pixel
#: sharp (bilinear blurs by about half a pixel); its overshoot is clipped
INTERPOLATION = "cubic"


def _sample(image: np.ndarray, table: RemapTable) -> np.ndarray:
    import cv2

    flags = cv2.INTER_CUBIC if INTERPOLATION == "cubic" else cv2.INTER_LINEAR
    out = cv2.remap(image, table.map_x, table.map_y, flags, borderMode=cv2.BORDER_REPLICATE)
    if flags == cv2.INTER_CUBIC:
        np.clip(out, min(0.0, float(image.min())), max(1.0, float(image.max())), out=out)
    return out[:, :, None] if out.ndim == 2 else out


def _fill(out: np.ndarray, valid: np.ndarray, fill) -> np.ndarray:
    channels = out.shape[2]
    colour = np.asarray(tuple(fill) + (1.0,) * max(0, channels - len(fill)), dtype=out.dtype)[:channels]
    out[~valid] = colour
    return out


def distort(ideal_image: np.ndarray, table: RemapTable, fill=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    """The calibrated camera's image from the ideal render (rows top to bottom, any channels).

    Bicubic (``INTERPOLATION``); at the ideal render's own edge the edge pixels are repeated
    (the needed region lies ``MARGIN_PX`` inside it anyway); pixels without a ray get ``fill``.
    """
    return _fill(_sample(ideal_image, table), table.valid, fill)


# --------------------------------------------------------------------------------------------
# layouts: one ideal view, or perspective views on tiles of the image


@dataclass(frozen=True)
class IdealLayout:
    """What is rendered for a preview: one or more ideal views, each serving the calibrated
    pixels whose ray it holds (``LayoutTable.owner``)."""

    views: tuple[IdealCamera, ...]

    @property
    def rendered_pixels(self) -> int:
        return sum(v.rendered_pixels for v in self.views)

    @property
    def density(self) -> float:
        return min(v.density for v in self.views)

    @property
    def kind(self) -> str:
        return self.views[0].kind if len(self.views) == 1 and self.views[0].serves is None else TILES

    def describe(self) -> str:
        if self.kind != TILES:
            return self.views[0].describe()
        tiles = ", ".join(f"{v.width}x{v.height}" for v in self.views)
        return f"{len(self.views)} perspective views ({tiles}), {self.density:.2f} px per output px"


@dataclass(frozen=True)
class LayoutTable:
    """For each view, where the calibrated pixels it serves sample its render."""

    tables: tuple[RemapTable, ...]
    valid: np.ndarray  # (H, W) bool: the pixel has a ray

    @property
    def owner(self) -> np.ndarray:
        """(H, W) index of the view each pixel samples, -1 for none."""
        out = np.full(self.valid.shape, -1, dtype=np.int16)
        for i, table in enumerate(self.tables):
            out[table.valid] = i
        return out


#: the cost of one more render, in rendered pixels: a fixed part (scene sync, start-up) and a
#: part per output pixel; a layout of more views must save more than that to be chosen.
#: Measured on 2 cores: Cycles syncs the demo scene in about the time it renders 40,000 pixels
#: at 16 samples; Workbench (on a software OpenGL) starts a render in the time of 150,000
RENDER_COST = {"CYCLES": (40_000, 0.03), "RASTER": (150_000, 0.05)}
#: a perspective tile sees at most this far from its axis
MAX_TILE_ANGLE = math.radians(70.0)
#: tiles per side tried, at most
MAX_TILES = 6


def _view_cost(model: CameraModel, render_cost) -> float:
    fixed, per_pixel = render_cost
    return fixed + per_pixel * model.width * model.height


def _look_along(forward: np.ndarray) -> np.ndarray:
    """Rows: a view's x (right), y (down), z (forward) in the camera frame, looking along
    ``forward`` with its down as near the camera's as can be."""
    z = forward / np.linalg.norm(forward)
    down = np.array([0.0, 1.0, 0.0])
    if abs(z @ down) > 0.95:
        down = np.array([0.0, 0.0, 1.0 if z[1] < 0 else -1.0])
    y = down - (down @ z) * z
    y /= np.linalg.norm(y)
    return np.array([np.cross(y, z), y, z])


def _tile_views(model: CameraModel, rays: np.ndarray, supersample: float, max_pixels: int,
                tiles: int) -> list[IdealCamera] | None:
    """The image cut into ``tiles`` x ``tiles`` blocks of pixels, each seen by a perspective view
    along its mean ray, cropped to the block's rays and with its own focal from the Jacobian
    over the block (one-pixel steps), so that every view is about as dense as the block needs;
    None when a block spans too wide an angle for a perspective view."""
    h, w = model.height, model.width
    grid = rays.reshape(h, w, 3)
    us = np.linspace(0, w, tiles + 1).round().astype(int)
    vs = np.linspace(0, h, tiles + 1).round().astype(int)
    found = []
    for row in range(tiles):
        for col in range(tiles):
            u0, u1, v0, v1 = us[col], us[col + 1], vs[row], vs[row + 1]
            if u1 <= u0 or v1 <= v0:
                continue
            block = grid[v0:v1, u0:u1]
            ok = np.isfinite(block[:, :, 0])
            if not ok.any():
                continue
            mean = block[ok].sum(axis=0)
            if np.linalg.norm(mean) < 1e-9 * ok.sum():
                return None
            rotation = _look_along(mean)
            local = block @ rotation.T
            if (local[ok][:, 2] <= math.cos(MAX_TILE_ANGLE)).any():
                return None
            with np.errstate(all="ignore"):
                g = local[:, :, :2] / np.where(local[:, :, 2:] > 1e-9, local[:, :, 2:], np.nan)
            name = f"tile {row + 1},{col + 1}" if tiles > 1 else ""
            found.append((name, rotation, g[ok], _pixel_stretch(g, ok), (int(u0), int(v0), int(u1), int(v1))))
    if not found:
        raise CalibrationError("the camera model gives no rays over its image: nothing to preview")
    scale = 1.0
    while True:
        views = []
        for name, rotation, g, stretch, block in found:
            focal = scale * supersample / stretch
            lo, hi = g.min(axis=0), g.max(axis=0)
            width, height = (int(v) for v in np.ceil(focal * (hi - lo) + 2 * MARGIN_PX + 1))
            gx0 = 0.5 * (lo[0] + hi[0]) - 0.5 * width / focal
            gy0 = 0.5 * (lo[1] + hi[1]) - 0.5 * height / focal
            views.append(IdealCamera(PERSPECTIVE, width, height, focal, -focal * gx0 - 0.5, -focal * gy0 - 0.5,
                                     focal * stretch, rotation=tuple(float(v) for v in rotation.ravel()), name=name,
                                     serves=block if tiles > 1 else None))
        if sum(v.rendered_pixels for v in views) <= max_pixels and max(max(v.width, v.height) for v in views) <= MAX_SIDE:
            return views
        scale *= 0.9


def _pixel_stretch(g: np.ndarray, mask: np.ndarray) -> float:
    """The smallest singular value of d g / d p over the pixels of ``mask`` (central
    differences of the per-pixel map ``g``, (H, W, 2); one-sided at the image edge)."""
    du = np.gradient(g, axis=1) if g.shape[1] > 1 else np.full_like(g, np.nan)
    dv = np.gradient(g, axis=0) if g.shape[0] > 1 else np.full_like(g, np.nan)
    a, c = du[mask].T
    b, d = dv[mask].T
    p, q, r = a * a + c * c, b * b + d * d, a * b + c * d
    with np.errstate(all="ignore"):
        smallest = np.sqrt(np.maximum(0.0, 0.5 * (p + q) - np.sqrt(0.25 * (p - q) ** 2 + r * r)))
    smallest = smallest[np.isfinite(smallest) & (smallest > 0)]
    if smallest.size == 0:
        raise CalibrationError("the camera model gives no rays over its image: nothing to preview")
    return float(smallest.min())


def choose_layout(model: CameraModel, supersample: float = 1.0, max_pixels: int = DEFAULT_MAX_PIXELS,
                  kinds=ALL_KINDS, render_cost=RENDER_COST["CYCLES"]) -> IdealLayout:
    """The cheapest layout of ``kinds`` that sees every ray of ``model``'s image: one ideal camera
    (``choose_ideal_camera``) or perspective views on tiles of the image (``TILES``: 1 x 1 up
    to ``MAX_TILES`` per side), whichever renders the fewest pixels, counting ``render_cost``
    (``RENDER_COST``) for each render beyond the first. Rasterisers take
    ``(PERSPECTIVE, TILES)`` and ``RENDER_COST["RASTER"]``."""
    if not (math.isfinite(supersample) and supersample > 0):
        raise CalibrationError(f"supersample must be a positive number, got {supersample!r}")
    candidates = []
    single = [k for k in kinds if k != TILES]
    overhead = _view_cost(model, render_cost)
    if single:
        try:
            candidates.append(IdealLayout((choose_ideal_camera(model, supersample, max_pixels, single),)))
        except CalibrationError:
            if TILES not in kinds:
                raise

    def cost(layout):
        return layout.rendered_pixels + overhead * (len(layout.views) - 1)

    # tiles hold at least the image's pixels, and more renders: a single view at that is cheaper
    # whatever they are, and a panorama (which sees every ray) is near it
    good_enough = candidates and (candidates[0].rendered_pixels <= model.width * model.height * supersample ** 2
                                  or set(kinds) & {FISHEYE, EQUIRECTANGULAR, POLYNOMIAL})
    if TILES in kinds and not good_enough:
        rays = model.unproject(model.pixel_grid())
        previous = math.inf
        for tiles in range(1, MAX_TILES + 1):
            views = _tile_views(model, rays, supersample, max_pixels, tiles)
            if views is None:  # a tile too wide for a perspective view: try smaller ones
                continue
            layout = IdealLayout(tuple(views))
            candidates.append(layout)
            if cost(layout) > previous:
                break  # past the best: more tiles only add renders
            previous = cost(layout)
    if not candidates:
        raise CalibrationError(f"no ideal camera ({', '.join(kinds)}) can see every ray of this image")
    return min(candidates, key=cost)


def layout_table(model: CameraModel, layout: IdealLayout) -> LayoutTable:
    """Each calibrated pixel's ray goes to one view: the one serving its tile, else the only one."""
    rays = model.unproject(model.pixel_grid())
    ok = np.isfinite(rays[:, 0])
    if len(layout.views) == 1 and layout.views[0].serves is None:
        table = _view_table(model, layout.views[0], rays, ok)
        return LayoutTable((table,), table.valid.copy())
    tables = []
    for view in layout.views:
        u0, v0, u1, v1 = view.serves
        served = np.zeros((model.height, model.width), dtype=bool)
        served[v0:v1, u0:u1] = True
        tables.append(_view_table(model, view, rays, ok & served.ravel()))
    valid = np.zeros((model.height, model.width), dtype=bool)
    for table in tables:
        valid |= table.valid
    return LayoutTable(tuple(tables), valid)


def distort_layout(images, table: LayoutTable, fill=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    """The calibrated camera's image from the renders of a layout's views (in its order)."""
    images = list(images)
    if len(images) != len(table.tables):
        raise ValueError(f"{len(table.tables)} view(s), {len(images)} image(s)")
    out = None
    for image, view in zip(images, table.tables):
        sampled = _sample(image, view)
        if out is None:
            out = sampled
        else:
            out[view.valid] = sampled[view.valid]
    return _fill(out, table.valid, fill)


#: the spread of a colour channel over the image, at most, that still counts as one colour: an
#: 8-bit step (a plain world renders without noise; anything in view shades, so it spreads more)
ONE_COLOUR_TOLERANCE = 1.0 / 255


def nothing_in_view(pixels: np.ndarray, valid: np.ndarray, tolerance: float = ONE_COLOUR_TOLERANCE) -> bool:
    """True when every pixel with a ray (``valid``) has the same colour within ``tolerance``
    per channel (RGB; the alpha too, when there is one): the render shows the world's background
    alone, nothing in view. An image without a valid pixel also shows nothing."""
    seen = np.asarray(pixels)[np.asarray(valid, dtype=bool)]
    if seen.size == 0:
        return True
    seen = seen.reshape(len(seen), -1)[:, :4]
    return bool(np.all(seen.max(axis=0) - seen.min(axis=0) <= tolerance))


# --------------------------------------------------------------------------------------------
# reuse: the same camera at the same settings has the same layout (a moving rig, frame after
# frame, renders it again and again)

_CACHE: dict = {}
_CACHE_SIZE = 8


def cached_layout(camera: dict, scale: float, supersample: float, max_pixels: int, kinds,
                  path: str = "", render_cost=RENDER_COST["CYCLES"]) -> tuple[CameraModel, IdealLayout, LayoutTable]:
    """``preview_model``, ``choose_layout`` and ``layout_table`` for a ``cameras[]`` entry, from
    a small cache keyed by the entry's values and the settings (a changed coefficient is
    another key). The tables are shared: treat them as read-only."""
    import json

    key = (json.dumps(camera, sort_keys=True, default=str), float(scale), float(supersample), int(max_pixels),
           tuple(kinds), tuple(render_cost))
    hit = _CACHE.pop(key, None)
    if hit is None:
        model = preview_model(camera, scale, path)
        layout = choose_layout(model, supersample, max_pixels, kinds, render_cost)
        hit = (model, layout, layout_table(model, layout))
    _CACHE[key] = hit  # the most recent last
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    return hit
