"""A smooth calibration trajectory in front of a stationary target, with its exact derivatives,
and the IMU samples it makes.

World frame: Z up (the manual's), metres, seconds. The target stands vertically, its printed
face towards -Y; at the base pose camera 0 looks at the target's centre from ``distance``
metres (its OpenCV X along world X, Y down, Z along world +Y), and the world origin is camera
0's base position.

The motion: an orbit about the target's centre, ``Q(t) = Rz(yaw) Rx(pitch) Ry(roll)`` (yaw about
the vertical, pitch about the horizontal, roll about the viewing axis: every rotation axis),
and a shift ``delta(t)`` of the rig in camera 0's base frame (every translation axis)::

    R_imu(t) = Q(t) R_imu,base
    p_imu(t) = c + Q(t) (p_imu,base - c + R_cam0,base delta(t))

Each of the six channels is a sum of two sinusoids (frequencies and phases from the seed), so
every derivative is analytic: the gyroscope is ``R_imu^T omega_world`` and the accelerometer
the specific force ``R_imu^T (p'' + g Z)``, both in the IMU frame, to float64 round-off.
Until every target corner is inside every camera's image with a margin at every frame, seen at
less than 65 degrees from the target's normal, the rig steps back (up to twice the distance at
which the target spans 70 % of camera 0's image), then the amplitudes shrink (by 15 % a step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..lenses.camera_models import camera_model_from_json
from ..errors import CalibrationError

#: standard gravity [m/s^2]; the world's gravity vector is (0, 0, -GRAVITY)
GRAVITY = 9.80665

# channel order: yaw, pitch, roll [rad]; shift x, y, z in camera 0's base frame [in distances]
_AMPLITUDES = np.array([0.75, 0.60, 0.50, 0.06, 0.05, 0.12])
_FREQUENCIES = (0.10, 0.40)  # Hz, the range the seed draws from
_MARGIN = 0.04  # of the image size, on each side
_MAX_OBLIQUE = math.radians(65.0)
_IMAGE_FILL = 0.7  # of the image the target's width (or height) spans at the base pose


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


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1], out[..., 2, 2] = c, -s, s, c, 1.0
    return out


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    out[..., 0, 0], out[..., 1, 1], out[..., 1, 2], out[..., 2, 1], out[..., 2, 2] = 1.0, c, -s, s, c
    return out


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 2], out[..., 1, 1], out[..., 2, 0], out[..., 2, 2] = c, s, 1.0, -s, c
    return out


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
    imu_to_world_base: np.ndarray  # (4, 4)
    cam0_rotation_base: np.ndarray  # (3, 3) camera 0's base orientation in the world
    distance: float
    channels: Channels
    scale: float = 1.0  # of the amplitudes, after the visibility shrink

    def motion(self, t) -> Motion:
        value, rate, accel = self.channels.derivatives(t)
        scale = np.array([self.scale] * 3 + [self.scale * self.distance] * 3)
        value, rate, accel = value * scale, rate * scale, accel * scale
        yaw, pitch, roll = value[:, 0], value[:, 1], value[:, 2]
        dyaw, dpitch, droll = rate[:, 0], rate[:, 1], rate[:, 2]
        ddyaw, ddpitch, ddroll = accel[:, 0], accel[:, 1], accel[:, 2]
        rz, rx, ry = _rz(yaw), _rx(pitch), _ry(roll)
        rzx = rz @ rx
        q = rzx @ ry
        ez = np.array([0.0, 0.0, 1.0])
        u1 = rz[:, :, 0]  # Rz e_x
        u2 = rzx[:, :, 1]  # Rz Rx e_y
        omega_zx = dyaw[:, None] * ez + dpitch[:, None] * u1
        omega = omega_zx + droll[:, None] * u2
        alpha = (ddyaw[:, None] * ez + ddpitch[:, None] * u1 + dpitch[:, None] * np.cross(dyaw[:, None] * ez, u1)
                 + ddroll[:, None] * u2 + droll[:, None] * np.cross(omega_zx, u2))
        base = self.imu_to_world_base
        v = (base[:3, 3] - self.centre) + value[:, 3:] @ self.cam0_rotation_base.T
        dv = rate[:, 3:] @ self.cam0_rotation_base.T
        ddv = accel[:, 3:] @ self.cam0_rotation_base.T
        qv = np.einsum("nij,nj->ni", q, v)
        qdv = np.einsum("nij,nj->ni", q, dv)
        qddv = np.einsum("nij,nj->ni", q, ddv)
        position = self.centre + qv
        velocity = np.cross(omega, qv) + qdv
        acceleration = (np.cross(alpha, qv) + np.cross(omega, np.cross(omega, qv)) + 2.0 * np.cross(omega, qdv)
                        + qddv)
        poses = np.zeros((len(position), 4, 4))
        poses[:, :3, :3] = q @ base[:3, :3]
        poses[:, :3, 3] = position
        poses[:, 3, 3] = 1.0
        return Motion(poses, velocity, acceleration, omega)


def make_trajectory(calibration_json: dict, layout, seed: int, check_times) -> Trajectory:
    """The trajectory for a calibration (its ``cameras[]``, camera 0 aimed at the target) and a
    target layout (``targets.TargetLayout``); amplitudes shrunk until the target stays in view of
    every camera at ``check_times`` (the frame times)."""
    cameras = calibration_json["cameras"]
    models = [camera_model_from_json(c, f"cameras[{i}]") for i, c in enumerate(cameras)]
    imu_to_cams = [np.array(c["imuToCamera"], dtype=np.float64) for c in cameras]
    cam0 = models[0]
    width, height = layout.size
    distance = max(width * cam0.fx / (_IMAGE_FILL * cam0.width), height * cam0.fy / (_IMAGE_FILL * cam0.height))
    # the target: x along world X, y along world Z (up), its normal (z) towards -Y; centred at (0, d, 0)
    target_rotation = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    centre = np.array([0.0, distance, 0.0])
    target_to_world = np.eye(4)
    target_to_world[:3, :3] = target_rotation
    target_to_world[:3, 3] = centre - target_rotation @ layout.centre
    cam0_rotation = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # OpenCV X, Y down, Z = +Y
    cam0_to_world = np.eye(4)
    cam0_to_world[:3, :3] = cam0_rotation
    imu_to_world_base = cam0_to_world @ imu_to_cams[0]
    rng = np.random.default_rng(seed)
    count = len(_AMPLITUDES)
    amplitude = np.column_stack([_AMPLITUDES * 0.7, _AMPLITUDES * 0.3])
    amplitude = amplitude * rng.choice([-1.0, 1.0], size=(count, 2))
    frequency = rng.uniform(*_FREQUENCIES, size=(count, 2))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(count, 2))
    channels = Channels(amplitude, frequency, phase)
    normal_world = target_to_world[:3, 2]
    times = np.asarray(check_times, dtype=np.float64)
    scale, base_distance = 1.0, distance
    for _ in range(60):
        trajectory = Trajectory(centre, target_to_world.copy(), imu_to_world_base, cam0_rotation, float(distance),
                                channels, scale)
        points_world = layout.points @ target_to_world[:3, :3].T + target_to_world[:3, 3]
        if times.size == 0 or _target_in_view(trajectory, times, models, imu_to_cams, points_world, normal_world):
            return trajectory
        # step back first (the views keep their tilt, which pins the focal length down), then move less
        if distance < 2.0 * base_distance:
            distance *= 1.06
            centre = np.array([0.0, distance, 0.0])
            target_to_world[:3, 3] = centre - target_rotation @ layout.centre
        else:
            scale *= 0.85
    raise CalibrationError("the target does not stay in view of every camera on any trajectory tried "
                           "(are the cameras pointing the same way?)", "cameras")


def _target_in_view(trajectory: Trajectory, times, models, imu_to_cams, points_world, normal_world) -> bool:
    poses = trajectory.motion(times).imu_to_world
    world_to_imu = np.linalg.inv(poses)
    for model, imu_to_cam in zip(models, imu_to_cams):
        world_to_cam = imu_to_cam @ world_to_imu  # (N, 4, 4)
        points = np.einsum("nij,mj->nmi", world_to_cam[:, :3, :3], points_world) + world_to_cam[:, None, :3, 3]
        if not (points[..., 2] > 0.05 * trajectory.distance).all():
            return False
        pixels = model.project(points.reshape(-1, 3)).reshape(points.shape[:2] + (2,))
        mx, my = _MARGIN * model.width, _MARGIN * model.height
        inside = (np.isfinite(pixels).all(-1) & (pixels[..., 0] > mx - 0.5) & (pixels[..., 0] < model.width - 0.5 - mx)
                  & (pixels[..., 1] > my - 0.5) & (pixels[..., 1] < model.height - 0.5 - my))
        if not inside.all():
            return False
        centre_cam = np.einsum("nij,j->ni", world_to_cam[:, :3, :3], trajectory.centre) + world_to_cam[:, :3, 3]
        normal_cam = np.einsum("nij,j->ni", world_to_cam[:, :3, :3], normal_world)
        cos = -(centre_cam * normal_cam).sum(-1) / np.linalg.norm(centre_cam, axis=-1)
        if not (cos > math.cos(_MAX_OBLIQUE)).all():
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
