"""A smooth calibration trajectory in front of a stationary target that brings the target into
every region of every image, with its exact derivatives, and the IMU samples it makes.

World frame: Z up (the manual's), metres, seconds. The target stands vertically, its printed
face towards -Y; at the base pose camera 0 looks at the target's centre ``c`` from ``distance``
metres (its OpenCV X along world X, Y down, Z along world +Y), and the world origin is camera
0's base position.

The motion has three parts, each analytic in time:

- an orbit about the target's centre, ``Q(t) = Rz(yaw) Rx(pitch) Ry(roll)`` (yaw about the
  vertical, pitch about the horizontal, roll about the viewing axis): the views' tilts;
- a range ``k(t)`` (about 0.6 to 1.4) of the base distance, on its own slower channel;
- a sweep: camera 0 turns about its own centre, ``L(t) = Ry(a) Rx(b)`` in its frame, so that
  the target's centre runs a Lissajous path over the image, ``a = s_x(t) g_x(k)``,
  ``b = s_y(t) g_y(k)`` with ``s`` a sinusoid of amplitude 1 and ``g(k) = scale (A - B / k)``:
  ``A`` the angle from the optical axis to the image's edge, ``B`` the target's angular
  half-size at the base distance (all of it for a checkerboard, which must be seen whole; a
  part for an AprilGrid, whose tags are found one by one, so that its corners reach the
  image's corners and edges). The nearer the target, the bigger it looks and the less the
  camera turns.

Camera 0's pose and the IMU's::

    R_cam0(t) = Q(t) R_cam0,base L(t)          p_cam0(t) = c + k(t) Q(t) (p_cam0,base - c)
    R_imu(t) = R_cam0(t) R_imu->cam0            p_imu(t) = p_cam0(t) + R_cam0(t) t_imu->cam0

Each rotation is a chain of turns about their own axes, so the angular velocity and
acceleration are sums over the chain; the gyroscope is ``R_imu^T omega_world`` and the
accelerometer the specific force ``R_imu^T (p'' + g Z)``, both in the IMU frame, to float64
round-off. The seed draws the frequencies (as cycles over the recording's length, within
hand-held rates), phases and signs. Until the target stays in front of every camera, at less
than 75 degrees from its normal, a checkerboard whole inside every image and a third of an
AprilGrid's corners inside every image at every frame, the sweep shrinks (by 10 % a step),
then the orbit; and if the fastest turn is beyond ``MAX_RATE``, every frequency slows down.

The base distance puts the smallest tag (square) at the size it is found at (below) at the
far end of the range, tilted by 50 degrees, unless the target would then span more than 0.9 of
camera 0's image at the base distance (an AprilGrid, which may leave the image in part) or 0.6
(a checkerboard, kept whole): a small target on a small image is found near and lost far, and
``corner_views`` says so frame by frame.

``corner_views`` says which corners a detector would find at each frame (the same rules), the
truth behind a recording's coverage (``coverage.py``). Its sizes are measured, not guessed: on
a 480 x 300 Kannala-Brandt recording of a 4 x 3 AprilGrid (20 frames, tags of 16 to 70 px,
tilts to 60 degrees; ``tests/synthetic/test_record.py``), ``targets.detect_tags`` found 82 % of
the whole tags in view whose shortest side was 24 px or more, 91 % at 30 px and more, 93 % at
36 px; hence 30 px (3 px a cell of Kalibr's 10-cell tags). It found as many tags again below
30 px: the rule is what a detector can be counted on for, not all it may find. Obliquity up to
75 degrees is carried by the shortest side's foreshortening (tags tilted less than 50
degrees: 93 % at 30 px). Checkerboards (12 px
squares) were found whole in every frame of a 640 x 480 pair the rule said they would be.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..lenses.camera_models import camera_model_from_json
from ..errors import CalibrationError
from ..calibration.formats.kalibr_target import AprilGrid

#: standard gravity [m/s^2]; the world's gravity vector is (0, 0, -GRAVITY)
GRAVITY = 9.80665
#: the fastest turn of the rig [rad/s], below what the SDK's VIO tracks (about 1.5)
MAX_RATE = 1.3

_ORBIT = np.array([0.80, 0.62, 0.50])  # yaw, pitch, roll amplitudes [rad]: tilts up to ~50 degrees
_RANGE = (0.30, 0.12)  # of the base distance: 0.58x to 1.42x
_RANGE_MAX = 1.0 + sum(_RANGE)
_FILL = 0.40  # of camera 0's image the target spans at the base distance
_FILL_MAX = {True: 0.9, False: 0.6}  # at most, for an AprilGrid (may leave the image in part) and a checkerboard
_MIN_TAG_PX = 30.0  # an AprilGrid tag's shortest side, to be found (measured: the module's docstring)
_MIN_SQUARE_PX = 12.0  # a checkerboard square's
_EDGE_PX = 3.0  # corners this close to the image's edge are not found
_EDGE_MARGIN = 0.02  # of the image: the sweep's turn ends this far in
_APRILGRID_REACH = 0.35  # of the grid's half-size kept in at the sweep's ends (its tags are found one by one)
_MAX_OBLIQUE = math.radians(75.0)  # of the ray to a corner from the target's normal
_MIN_INSIDE_APRILGRID = 1.0 / 3.0  # of the corners inside every image at every frame


def _cycles_to_hz(cycles, length: float, low: float, high: float) -> np.ndarray:
    return np.clip(np.asarray(cycles, dtype=np.float64) / length, low, high)


@dataclass(frozen=True)
class Channels:
    """``value(t) = sum_k amplitude[k] sin(2 pi frequency[k] t + phase[k])`` per channel."""

    amplitude: np.ndarray  # (C, K)
    frequency: np.ndarray  # (C, K) Hz
    phase: np.ndarray  # (C, K) rad

    def derivatives(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value, first, second derivative), each (N, C)."""
        t = np.asarray(t, dtype=np.float64).reshape(-1, 1, 1)
        w = 2.0 * np.pi * self.frequency
        angle = w * t + self.phase
        s, c = np.sin(angle), np.cos(angle)
        a = self.amplitude
        return (a * s).sum(-1), (a * w * c).sum(-1), (-a * w * w * s).sum(-1)

    def slowed(self, factor: float) -> "Channels":
        return Channels(self.amplitude, self.frequency * factor, self.phase)


def _rotation(axis: int, a) -> np.ndarray:
    """(N, 3, 3) turns by ``a`` about axis 0 (x), 1 (y) or 2 (z)."""
    c, s = np.cos(a), np.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out = np.zeros(a.shape + (3, 3))
    out[..., axis, axis] = 1.0
    out[..., i, i], out[..., i, j], out[..., j, i], out[..., j, j] = c, -s, s, c
    return out


def _chain(count: int, factors) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The product of ``factors`` (constant (3, 3) matrices, or ``(axis, angle, rate, acceleration)``
    turns about their own axis) and its angular velocity and acceleration in the world: each
    turn's axis is ``u_k = P_k e_k`` (``P_k`` the product before it), ``omega = sum a_k' u_k``,
    ``alpha = sum a_k'' u_k + a_k' (omega_<k x u_k)``."""
    prefix = np.broadcast_to(np.eye(3), (count, 3, 3)).copy()
    omega, alpha = np.zeros((count, 3)), np.zeros((count, 3))
    for factor in factors:
        if isinstance(factor, np.ndarray):
            prefix = prefix @ factor
            continue
        axis, a, da, dda = factor
        u = prefix[:, :, axis]
        alpha = alpha + dda[:, None] * u + da[:, None] * np.cross(omega, u)
        omega = omega + da[:, None] * u
        prefix = prefix @ _rotation(axis, a)
    return prefix, omega, alpha


@dataclass(frozen=True)
class Motion:
    """Poses and derivatives at some times (arrays of N)."""

    imu_to_world: np.ndarray  # (N, 4, 4)
    velocity: np.ndarray  # (N, 3) world
    acceleration: np.ndarray  # (N, 3) world, without gravity
    angular_velocity: np.ndarray  # (N, 3) world

    @property
    def rotation(self) -> np.ndarray:
        return self.imu_to_world[:, :3, :3]

    @property
    def position(self) -> np.ndarray:
        return self.imu_to_world[:, :3, 3]

    def gyroscope(self) -> np.ndarray:
        """rad/s in the IMU frame."""
        return np.einsum("nji,nj->ni", self.rotation, self.angular_velocity)

    def accelerometer(self) -> np.ndarray:
        """Specific force in m/s^2 in the IMU frame: at rest and level it reads +GRAVITY on the
        IMU axis that points up."""
        return np.einsum("nji,nj->ni", self.rotation, self.acceleration + np.array([0.0, 0.0, GRAVITY]))


@dataclass(frozen=True)
class Trajectory:
    centre: np.ndarray  # (3,) world position of the target's centre
    target_to_world: np.ndarray  # (4, 4)
    imu_to_cam0: np.ndarray  # (4, 4)
    cam0_rotation_base: np.ndarray  # (3, 3) camera 0's base orientation in the world
    distance: float  # the base distance [m]
    orbit: Channels  # yaw, pitch, roll [rad]
    range: Channels  # k - 1 (one channel)
    sweep: Channels  # s_x, s_y (amplitude 1)
    reach: np.ndarray  # (2, 2): (A, B) [rad] of the sweep's turn about camera 0's y and x axes
    scale: float = 1.0  # of the sweep, after the visibility shrink
    orbit_scale: float = 1.0  # of the orbit's tilts, after the visibility shrink

    @property
    def imu_to_world_base(self) -> np.ndarray:
        cam0_to_world = np.eye(4)
        cam0_to_world[:3, :3] = self.cam0_rotation_base
        return cam0_to_world @ self.imu_to_cam0

    def ranges(self, t) -> np.ndarray:
        """k(t): the distance over the base distance."""
        return 1.0 + self.range.derivatives(t)[0][:, 0]

    def motion(self, t) -> Motion:
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        n = len(t)
        angle, rate, accel = (x * self.orbit_scale for x in self.orbit.derivatives(t))
        orbit = [(2, angle[:, 0], rate[:, 0], accel[:, 0]), (0, angle[:, 1], rate[:, 1], accel[:, 1]),
                 (1, angle[:, 2], rate[:, 2], accel[:, 2])]
        k, dk, ddk = (x[:, 0] for x in self.range.derivatives(t))
        k = k + 1.0
        s, ds, dds = self.sweep.derivatives(t)
        turns = []
        for axis, (a_edge, b_half) in zip((1, 0), self.reach):  # a about camera 0's y, b about its x
            g = self.scale * (a_edge - b_half / k)
            dg = self.scale * b_half * dk / k**2
            ddg = self.scale * b_half * (ddk / k**2 - 2.0 * dk**2 / k**3)
            c = 0 if axis == 1 else 1
            turns.append((axis, s[:, c] * g, ds[:, c] * g + s[:, c] * dg,
                          dds[:, c] * g + 2.0 * ds[:, c] * dg + s[:, c] * ddg))
        q, omega_q, alpha_q = _chain(n, orbit)
        rotation, omega, alpha = _chain(n, orbit + [self.cam0_rotation_base] + turns)
        qu = q @ (-self.distance * np.array([0.0, 1.0, 0.0]))  # Q (p_cam0,base - c)
        w_qu = np.cross(omega_q, qu)
        p_cam = self.centre + k[:, None] * qu
        v_cam = dk[:, None] * qu + k[:, None] * w_qu
        a_cam = (ddk[:, None] * qu + 2.0 * dk[:, None] * w_qu
                 + k[:, None] * (np.cross(alpha_q, qu) + np.cross(omega_q, w_qu)))
        lever = rotation @ self.imu_to_cam0[:3, 3]  # R_cam0 t_imu->cam0
        w_lever = np.cross(omega, lever)
        poses = np.zeros((n, 4, 4))
        poses[:, :3, :3] = rotation @ self.imu_to_cam0[:3, :3]
        poses[:, :3, 3] = p_cam + lever
        poses[:, 3, 3] = 1.0
        return Motion(poses, v_cam + w_lever, a_cam + np.cross(alpha, lever) + np.cross(omega, w_lever), omega)


def _edge_angles(model, margin: float) -> tuple[float, float]:
    """The angles from the optical axis to the image's nearer left/right and top/bottom edges,
    ``margin`` of the image in (the lens's valid region where it ends first)."""
    mx, my = margin * model.width, margin * model.height
    pixels = np.array([[mx - 0.5, model.cy], [model.width - 0.5 - mx, model.cy],
                       [model.cx, my - 0.5], [model.cx, model.height - 0.5 - my]])
    rays = model.unproject(pixels)
    limit = 0.95 * model.max_ray_angle
    angles = []
    for ray, along in zip(rays, (0, 0, 1, 1)):
        angles.append(min(math.atan2(abs(ray[along]), ray[2]), limit) if np.isfinite(ray).all() else limit)
    return min(angles[0], angles[1]), min(angles[2], angles[3])


def make_trajectory(calibration_json: dict, layout, seed: int, check_times, length: float | None = None) -> Trajectory:
    """The trajectory for a calibration (its ``cameras[]``, camera 0 aimed at the target), a
    target layout (``targets.TargetLayout``) and a recording of ``length`` seconds (by default
    the span of ``check_times``, the frame times), shrunk until the target stays in view of
    every camera at ``check_times``."""
    cameras = calibration_json["cameras"]
    models = [camera_model_from_json(c, f"cameras[{i}]") for i, c in enumerate(cameras)]
    imu_to_cams = [np.array(c["imuToCamera"], dtype=np.float64) for c in cameras]
    times = np.asarray(check_times, dtype=np.float64).reshape(-1)
    if length is None:
        length = float(times[0] + times[-1]) if times.size else 10.0  # frames at (k + 1/2) / fps
    length = max(float(length), 1e-3)
    cam0 = models[0]
    width, height = layout.size
    fill_distance = max(width * cam0.fx / (_FILL * cam0.width), height * cam0.fy / (_FILL * cam0.height))
    # near enough that the smallest tag (square) is still found at the farthest range, tilted by 50 degrees
    target = layout.target
    element, least = ((target.tag_size, _MIN_TAG_PX) if isinstance(target, AprilGrid)
                      else (min(target.col_spacing, target.row_spacing), _MIN_SQUARE_PX))
    element_distance = min(cam0.fx, cam0.fy) * element * math.cos(math.radians(50.0)) / (least * _RANGE_MAX)
    fill_max = _FILL_MAX[isinstance(target, AprilGrid)]
    distance = max(min(fill_distance, element_distance), fill_distance * _FILL / fill_max)
    target_rotation = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    centre = np.array([0.0, distance, 0.0])
    target_to_world = np.eye(4)
    target_to_world[:3, :3] = target_rotation
    target_to_world[:3, 3] = centre - target_rotation @ layout.centre
    cam0_rotation = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # OpenCV X, Y down, Z = +Y

    rng = np.random.default_rng(seed)
    signs = rng.choice([-1.0, 1.0], size=(3, 2))
    orbit_cycles = rng.uniform(1.0, 2.0, size=3)
    orbit = Channels(np.column_stack([_ORBIT * 0.7, _ORBIT * 0.3]) * signs,
                     _cycles_to_hz(np.column_stack([orbit_cycles, orbit_cycles * rng.uniform(2.0, 3.0, 3)]), length,
                                   0.03, 0.30),
                     rng.uniform(0.0, 2.0 * np.pi, size=(3, 2)))
    range_cycles = rng.uniform(1.2, 1.6)
    distance_range = Channels(np.array([_RANGE]), _cycles_to_hz([[range_cycles, range_cycles * rng.uniform(2.2, 2.8)]],
                                                                 length, 0.03, 0.20),
                              rng.uniform(0.0, 2.0 * np.pi, size=(1, 2)))
    sweep_cycles = rng.uniform(3.0, 3.6)
    sweep = Channels(np.ones((2, 1)), _cycles_to_hz([[sweep_cycles], [sweep_cycles * rng.uniform(1.35, 1.55)]], length,
                                                    0.05, 0.35),
                     rng.uniform(0.0, 2.0 * np.pi, size=(2, 1)))
    edge_x, edge_y = _edge_angles(cam0, _EDGE_MARGIN)
    kept = 1.0 if not isinstance(target, AprilGrid) else _APRILGRID_REACH
    reach = np.array([[edge_x, kept * math.atan(0.5 * width / distance)],
                      [edge_y, kept * math.atan(0.5 * height / distance)]])
    imu_to_cam0 = imu_to_cams[0]

    def build(scale, orbit_scale, slow):
        return Trajectory(centre, target_to_world, imu_to_cam0, cam0_rotation, float(distance), orbit.slowed(slow),
                          distance_range.slowed(slow), sweep.slowed(slow), reach, scale, orbit_scale)

    # the fastest turn, at 100 Hz over the recording
    dense = np.linspace(0.0, length, int(math.ceil(length * 100.0)) + 1)
    scale, orbit_scale = 1.0, 1.0
    for attempt in range(60):
        trajectory = build(scale, orbit_scale, 1.0)
        if times.size == 0 or _target_in_view(trajectory, times, models, imu_to_cams, layout):
            break
        if attempt < 30:
            scale *= 0.9  # a smaller sweep first: the tilts pin the focal length down
        else:
            orbit_scale *= 0.85
    else:
        raise CalibrationError("the target does not stay in view of every camera on any trajectory tried "
                               "(are the cameras pointing the same way?)", "cameras")
    fastest = float(np.linalg.norm(trajectory.motion(dense).angular_velocity, axis=1).max())
    if fastest > MAX_RATE:
        trajectory = build(scale, orbit_scale, MAX_RATE / fastest)  # the same path, slower
    return trajectory


# --------------------------------------------------------------------------------------------
# what a detector would find


def _tag_corners(grid: AprilGrid) -> np.ndarray:
    """(tags, 4) indices of each tag's corners in ``targets.aprilgrid_points``' order, around it."""
    columns = 2 * grid.tag_cols
    out = []
    for row in range(grid.tag_rows):
        for col in range(grid.tag_cols):
            first = (2 * row) * columns + 2 * col
            out.append([first, first + 1, first + columns + 1, first + columns])
    return np.array(out, dtype=np.int64)


@dataclass(frozen=True)
class CornerViews:
    """One camera's view of every target corner at N frames."""

    pixels: np.ndarray  # (N, M, 2), NaN where the lens does not see the corner
    inside: np.ndarray  # (N, M) in front, in the lens's valid region, inside the image, not too oblique
    found: np.ndarray  # (N, M) what a detector finds: a whole tag (a whole checkerboard) inside, big enough


def corner_views(trajectory: Trajectory, calibration_json: dict, layout, times) -> list[CornerViews]:
    models = [camera_model_from_json(c, f"cameras[{i}]") for i, c in enumerate(calibration_json["cameras"])]
    imu_to_cams = [np.array(c["imuToCamera"], dtype=np.float64) for c in calibration_json["cameras"]]
    return _corner_views(trajectory, np.asarray(times, dtype=np.float64).reshape(-1), models, imu_to_cams, layout)


def target_in_cameras(trajectory: Trajectory, times, models, imu_to_cams, layout):
    """Per camera, at every time: the target's corners in the camera frame (N, M, 3), where its
    lens puts them (N, M, 2; NaN outside its valid region) and the world-to-camera rotations (N,
    3, 3), as a generator."""
    world_to_imu = np.linalg.inv(trajectory.motion(times).imu_to_world)
    target_to_world = trajectory.target_to_world
    points_world = layout.points @ target_to_world[:3, :3].T + target_to_world[:3, 3]
    for model, imu_to_cam in zip(models, imu_to_cams):
        world_to_cam = imu_to_cam @ world_to_imu  # (N, 4, 4)
        points = np.einsum("nij,mj->nmi", world_to_cam[:, :3, :3], points_world) + world_to_cam[:, None, :3, 3]
        with np.errstate(invalid="ignore", divide="ignore"):
            pixels = model.project(points.reshape(-1, 3)).reshape(points.shape[:2] + (2,))
        yield points, pixels, world_to_cam[:, :3, :3]


def _corner_views(trajectory, times, models, imu_to_cams, layout) -> list[CornerViews]:
    normal_world = trajectory.target_to_world[:3, 2]
    views = []
    for model, (points, pixels, rotation) in zip(models, target_in_cameras(trajectory, times, models, imu_to_cams,
                                                                            layout)):
        normal = np.einsum("nij,j->ni", rotation, normal_world)
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = -(points * normal[:, None, :]).sum(-1) / np.linalg.norm(points, axis=-1)
        u, v = pixels[..., 0], pixels[..., 1]
        inside = ((points[..., 2] > 0.05 * trajectory.distance) & np.isfinite(pixels).all(-1)
                  & (u >= _EDGE_PX - 0.5) & (u <= model.width - 0.5 - _EDGE_PX)
                  & (v >= _EDGE_PX - 0.5) & (v <= model.height - 0.5 - _EDGE_PX) & (cos > math.cos(_MAX_OBLIQUE)))
        views.append(CornerViews(pixels, inside, _found(layout.target, pixels, inside)))
    return views


def _found(target, pixels, inside) -> np.ndarray:
    if isinstance(target, AprilGrid):
        quads = _tag_corners(target)  # (T, 4)
        corners = pixels[:, quads]  # (N, T, 4, 2)
        sides = np.linalg.norm(corners - np.roll(corners, 1, axis=2), axis=-1).min(-1)
        tags = inside[:, quads].all(-1) & (np.nan_to_num(sides, nan=0.0) >= _MIN_TAG_PX)
        found = np.zeros_like(inside)
        for k in range(4):
            found[np.arange(len(found))[:, None], quads[None, :, k]] |= tags
        return found
    grid = pixels.reshape(len(pixels), target.target_rows, target.target_cols, 2)
    across = np.linalg.norm(np.diff(grid, axis=2), axis=-1).reshape(len(pixels), -1)
    down = np.linalg.norm(np.diff(grid, axis=1), axis=-1).reshape(len(pixels), -1)
    shortest = np.nan_to_num(np.minimum(across.min(-1), down.min(-1)), nan=0.0)
    whole = inside.all(-1) & (shortest >= _MIN_SQUARE_PX)
    return np.broadcast_to(whole[:, None], inside.shape).copy()


def _target_in_view(trajectory: Trajectory, times, models, imu_to_cams, layout) -> bool:
    world_to_imu = np.linalg.inv(trajectory.motion(times).imu_to_world)
    for model, imu_to_cam in zip(models, imu_to_cams):
        world_to_cam = imu_to_cam @ world_to_imu
        centre = np.einsum("nij,j->ni", world_to_cam[:, :3, :3], trajectory.centre) + world_to_cam[:, :3, 3]
        normal = np.einsum("nij,j->ni", world_to_cam[:, :3, :3], trajectory.target_to_world[:3, 2])
        if not (centre[:, 2] > 0.05 * trajectory.distance).all():
            return False
        cos = -(centre * normal).sum(-1) / np.linalg.norm(centre, axis=-1)
        if not (cos > math.cos(_MAX_OBLIQUE)).all():
            return False
    for view in _corner_views(trajectory, times, models, imu_to_cams, layout):
        if isinstance(layout.target, AprilGrid):
            if not (view.inside.mean(-1) >= _MIN_INSIDE_APRILGRID).all():
                return False
        elif not view.inside.all():
            return False
    return True


# --------------------------------------------------------------------------------------------
# times


@dataclass(frozen=True)
class Timing:
    length: float  # s
    fps: float  # frames per second
    imu_rate: float  # Hz
    time_offset: float = 0.0  # s: frame stamps = exposure midpoints + time_offset (the IMU's clock is true)

    @property
    def frame_count(self) -> int:
        return int(math.floor(self.length * self.fps + 1e-9))

    def frame_times(self) -> np.ndarray:
        """True exposure midpoints: the middle of each frame period."""
        return (np.arange(self.frame_count) + 0.5) / self.fps

    def frame_stamps(self) -> np.ndarray:
        return self.frame_times() + self.time_offset

    def imu_times(self) -> np.ndarray:
        return np.arange(int(math.floor(self.length * self.imu_rate + 1e-9)) + 1) / self.imu_rate


def check_timing(length, fps, imu_rate, time_offset=0.0) -> Timing:
    """CalibrationError (naming the option) for lengths, rates or offsets that make no recording."""
    for name, value in (("length", length), ("fps", fps), ("imu-rate", imu_rate)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise CalibrationError(f"must be a positive number, got {value!r}", f"--{name}")
    if not (isinstance(time_offset, (int, float)) and math.isfinite(time_offset)):
        raise CalibrationError(f"must be a finite number, got {time_offset!r}", "--time-offset")
    if imu_rate > 100_000:
        raise CalibrationError(f"{imu_rate!r} Hz is beyond any IMU (at most 100000)", "--imu-rate")
    if fps > 1000:
        raise CalibrationError(f"{fps!r} frames per second is beyond what this renders (at most 1000)", "--fps")
    timing = Timing(float(length), float(fps), float(imu_rate), float(time_offset))
    if timing.frame_count < 1:
        raise CalibrationError(f"{length!r} s at {fps!r} frames per second is not one frame", "--length")
    if timing.frame_count > 1_000_000 or length * imu_rate > 1e8:
        raise CalibrationError(f"{length!r} s is too long for one recording", "--length")
    return timing


def parse_frames(text: str | None, count: int) -> range:
    """``A:B`` (frames A to B-1; either side may be left out), or all frames for None / ''."""
    if text is None or text == "":
        return range(count)
    parts = text.split(":")
    if len(parts) != 2:
        raise CalibrationError(f"expected A:B (frames A to B-1), got {text!r}", "--frames")
    try:
        start = int(parts[0]) if parts[0].strip() else 0
        stop = int(parts[1]) if parts[1].strip() else count
    except ValueError:
        raise CalibrationError(f"expected whole numbers A:B, got {text!r}", "--frames") from None
    if not 0 <= start < stop <= count:
        raise CalibrationError(f"{text!r} is not a range of frames within 0:{count}", "--frames")
    return range(start, stop)


# --------------------------------------------------------------------------------------------
# IMU noise (Kalibr imu.yaml)

NOISE_FIELDS = ("accelerometer_noise_density", "accelerometer_random_walk",
                "gyroscope_noise_density", "gyroscope_random_walk")


@dataclass(frozen=True)
class ImuNoise:
    """Kalibr's continuous-time IMU noise: white noise densities (m/s^2/sqrt(Hz), rad/s/sqrt(Hz))
    and bias random walks (m/s^3/sqrt(Hz), rad/s^2/sqrt(Hz))."""

    accelerometer_noise_density: float = 0.0
    accelerometer_random_walk: float = 0.0
    gyroscope_noise_density: float = 0.0
    gyroscope_random_walk: float = 0.0

    def apply(self, gyro: np.ndarray, accel: np.ndarray, rate: float, seed: int):
        """(gyro, accel, gyro bias, accel bias): white noise of ``density * sqrt(rate)`` per
        sample and a bias that starts at 0 and walks by ``random_walk / sqrt(rate)`` per sample."""
        rng = np.random.default_rng([seed, 0x1A2B])
        n = len(gyro)

        def walk(sigma):
            steps = rng.standard_normal((n, 3)) * (sigma / math.sqrt(rate))
            steps[0] = 0.0
            return np.cumsum(steps, axis=0)

        gyro_bias, accel_bias = walk(self.gyroscope_random_walk), walk(self.accelerometer_random_walk)
        gyro = gyro + gyro_bias + rng.standard_normal((n, 3)) * self.gyroscope_noise_density * math.sqrt(rate)
        accel = accel + accel_bias + rng.standard_normal((n, 3)) * self.accelerometer_noise_density * math.sqrt(rate)
        return gyro, accel, gyro_bias, accel_bias


def load_imu_noise(path) -> ImuNoise:
    """The noise of a Kalibr ``imu.yaml``; CalibrationError names the file and field."""
    from ..calibration.formats import load_mapping

    data, fields = load_mapping(path)
    values = {}
    for key in NOISE_FIELDS:
        value = fields.number(fields.get(data, key, ""), key)
        if value < 0.0:
            raise fields.error(f"must not be negative, got {value!r}", key)
        values[key] = value
    return ImuNoise(**values)


def imu_yaml_text(noise: ImuNoise, rate: float) -> str:
    from ..calibration.formats import yaml_float

    lines = ["# Kalibr IMU noise model of this recording (continuous time)", "rostopic: /imu0",
             f"update_rate: {yaml_float(rate)}"]
    lines += [f"{key}: {yaml_float(getattr(noise, key))}" for key in NOISE_FIELDS]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# rotations


def quaternion_wxyz(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z), w >= 0, of (N, 3, 3) rotation matrices."""
    r = np.asarray(rotation, dtype=np.float64).reshape(-1, 3, 3)
    trace = np.trace(r, axis1=1, axis2=2)
    candidates = np.stack([trace, r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]], axis=1)
    best = candidates.argmax(axis=1)
    q = np.zeros((len(r), 4))
    for i, (m, k) in enumerate(zip(r, best)):
        if k == 0:
            s = math.sqrt(1.0 + trace[i]) * 2.0
            q[i] = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        elif k == 1:
            s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
            q[i] = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        elif k == 2:
            s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
            q[i] = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        else:
            s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
            q[i] = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q


def rotation_from_quaternion(q) -> np.ndarray:
    w, x, y, z = (np.asarray(q, dtype=np.float64) / np.linalg.norm(q))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
