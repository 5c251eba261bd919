"""A room around the target for synthetic recordings: walls, floor, ceiling and furniture at
other depths, so a VIO has features all over the image and parallax between them.

The room is sized from the plan, not from fixed numbers: the box that holds every camera
centre along the trajectory and the target's corners, grown by ``margin`` on every side (the
floor and ceiling too). The furniture (a table and boxes, drawn from the seed) stands on the
floor and is kept only where it hides nothing the cameras must see: no piece cuts a sight line
from a camera centre (at many times of the recording) to the target's corners and centre, and
none comes closer than ``clearance`` to a camera's path. Units: metres, the recording's world
(Z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CalibrationError

MARGIN = 1.5  # m of room beyond the path and the target on every side
CLEARANCE = 0.25  # m between the furniture and a camera's path
_SIGHT_SAMPLES = 120  # times along the recording whose sight lines the furniture must not cut
_FURNITURE_TRIES = 60


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the world: ``low`` and ``high`` corners (3,) [m]."""

    name: str
    low: np.ndarray
    high: np.ndarray

    @property
    def size(self) -> np.ndarray:
        return self.high - self.low


@dataclass(frozen=True)
class Room:
    inside: Box  # the walls, floor and ceiling are its faces, seen from within
    furniture: tuple[Box, ...]
    seed: int


def camera_centres(plan, times) -> np.ndarray:
    """(N * cameras, 3): every camera's centre in the world at ``times``."""
    poses = plan.trajectory.motion(times).imu_to_world
    centres = []
    for entry in plan.calibration.cameras:
        camera_to_imu = np.linalg.inv(np.asarray(entry.imu_to_camera, dtype=np.float64))
        centres.append(np.einsum("nij,j->ni", poses, camera_to_imu[:, 3])[:, :3])
    return np.concatenate(centres)


def target_points(plan) -> np.ndarray:
    """The target's four outer corners and centre in the world (5, 3)."""
    x0, y0, x1, y1 = plan.layout.extent
    local = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0],
                      [(x0 + x1) / 2, (y0 + y1) / 2, 0.0]])
    target_to_world = plan.trajectory.target_to_world
    return local @ target_to_world[:3, :3].T + target_to_world[:3, 3]


def _segments_hit_box(starts: np.ndarray, ends: np.ndarray, low: np.ndarray, high: np.ndarray) -> bool:
    """Whether any segment (starts[i] -> ends[i]) passes through the box (slab test)."""
    direction = ends - starts
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / direction
        t0 = (low - starts) * inverse
        t1 = (high - starts) * inverse
    t0 = np.where(np.isnan(t0), -np.inf, t0)
    t1 = np.where(np.isnan(t1), np.inf, t1)
    near = np.minimum(t0, t1).max(axis=1)
    far = np.maximum(t0, t1).min(axis=1)
    parallel_outside = (direction == 0) & ((starts < low) | (starts > high))
    hit = (near <= far) & (far >= 0.0) & (near <= 1.0) & ~parallel_outside.any(axis=1)
    return bool(hit.any())


def make_room(plan, margin: float = MARGIN, clearance: float = CLEARANCE) -> Room:
    """The room for a recording plan (``addon.synthetic.recording.Plan``)."""
    if not (isinstance(margin, (int, float)) and not isinstance(margin, bool) and 0.2 <= margin <= 50.0):
        raise CalibrationError(f"must be a number of metres from 0.2 to 50, got {margin!r}", "--room-margin")
    length = plan.timing.length
    times = np.linspace(0.0, length, _SIGHT_SAMPLES) if length > 0 else np.zeros(1)
    # the path of the recording's frame exposures, a little beyond its ends (motion blur, readout)
    times = np.concatenate([times, [-0.05, length + 0.05]])
    centres = camera_centres(plan, times)
    targets = target_points(plan)
    points = np.concatenate([centres, targets])
    low, high = points.min(axis=0) - margin, points.max(axis=0) + margin
    inside = Box("room", low, high)

    rng = np.random.default_rng([plan.seed, 0x524F4F4D])  # "ROOM": apart from the trajectory's draws
    starts = np.repeat(centres, len(targets), axis=0)
    ends = np.tile(targets, (len(centres), 1))

    def free(box_low, box_high) -> bool:
        if _segments_hit_box(starts, ends, box_low, box_high):
            return False
        grown_low, grown_high = box_low - clearance, box_high + clearance
        near_path = np.all((centres >= grown_low) & (centres <= grown_high), axis=1)
        in_room = np.all(box_low >= low - 1e-9) and np.all(box_high <= high + 1e-9)
        return bool(in_room and not near_path.any())

    furniture: list[Box] = []
    floor = low[2]
    span = high - low
    wanted = [("table", np.array([1.2, 0.7, 0.75]))] + [(f"box {k}", None) for k in range(6)]
    for name, size in wanted:
        for _ in range(_FURNITURE_TRIES):
            if size is None:
                piece = rng.uniform([0.25, 0.25, 0.2], [0.8, 0.8, 1.2])
            else:
                piece = size.copy()
                if rng.random() < 0.5:
                    piece[:2] = piece[1::-1]
            corner = low[:2] + rng.random(2) * np.maximum(span[:2] - piece[:2], 0.0)
            box_low = np.array([corner[0], corner[1], floor])
            box_high = box_low + piece
            if free(box_low, box_high) and not any(
                    np.all(box_low < b.high) and np.all(box_high > b.low) for b in furniture):
                furniture.append(Box(name, box_low, box_high))
                break
    return Room(inside, tuple(furniture), plan.seed)


def sight_lines_clear(room: Room, plan, times) -> bool:
    """Whether every camera sees the target's corners past the furniture at ``times``."""
    centres = camera_centres(plan, times)
    targets = target_points(plan)
    starts = np.repeat(centres, len(targets), axis=0)
    ends = np.tile(targets, (len(centres), 1))
    return not any(_segments_hit_box(starts, ends, b.low, b.high) for b in room.furniture)


TEXTURE_SIZE = 2048  # texels on a side
TEXTURE_METRES = 4.0  # the texture's side on the walls (it repeats beyond)
_CELLS = (8, 32, 128)  # cells on the texture's side: 50, 12.5 and 3 cm
DARK, LIGHT = 0.04, 0.85  # the darkest and lightest grey (the target's white is 1)


def texture(seed: int, size: int = TEXTURE_SIZE) -> np.ndarray:
    """The room's texture, float32 (size, size) in DARK..LIGHT: three scales of square cells of
    random grey, each grid shifted by a random offset and multiplied, so every texel has
    corners near it at every scale and no two places look alike (within the tile)."""
    rng = np.random.default_rng([seed, 0x54455854])  # "TEXT"
    out = np.ones((size, size))
    index = np.arange(size)
    for cells in _CELLS:
        grid = rng.uniform(0.25, 1.0, (cells + 1, cells + 1))
        offset = rng.integers(0, size // cells, 2)
        rows = ((index + offset[0]) * cells // size) % (cells + 1)
        cols = ((index + offset[1]) * cells // size) % (cells + 1)
        out *= grid[rows[:, None], cols[None, :]]
    low, high = np.percentile(out, [2, 98])
    return (DARK + (LIGHT - DARK) * np.clip((out - low) / (high - low), 0.0, 1.0)).astype(np.float32)
