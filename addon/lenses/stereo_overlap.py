"""What both cameras of a stereo pair see: the overlap of their fields of view, up to a depth,
as a mesh, with its volume and the depth where it starts (no bpy).

Each camera's field of view is the cone of its outline rays (``field_of_view.outline``: the
rays through the image border, or the edge of the lens's valid region), the same cone the
field-of-view meshes show. The overlap is the part of both cones in front of the pair: at a
depth from 0 to ``distance`` along the pair's forward axis (the mean of the two optical axes,
from the midpoint of the two centres).

Exact for the polyhedral cones, not an estimate: a cone need not be convex (a barrel-distorted
image's border is a pincushion of directions), so each cone is cut into convex wedges (its
optical axis and two consecutive outline rays; the outline is star-shaped about the axis), and
the overlap is the union of the pairwise intersections of the wedges, each a convex polyhedron
of eight half-spaces (three of each wedge, the two depth limits). The wedges of one cone do not
overlap, so the volumes add up. All of it is numpy on arrays of wedge pairs: the pairs that
cannot meet (a plane of one wedge has the other wedge's whole slab piece outside) are dropped
first, and each remaining polyhedron is found at once from the corners of all triples of its
planes (those inside every half-space), its faces ordered around their centres. The only
approximation is the polyhedral cone itself: it differs from the lens's curved one by the
chords between outline rays (with 64 rays, about 0.3 % of the volume of the manual's fisheye
pair; with 256, 0.02 %: the error falls as 1 / rays^2). A cone wider than a half-space (a ray
past 90 degrees from the forward axis) is also cut sideways, at ``LATERAL_LIMIT``.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from . import field_of_view
from ..errors import CalibrationError
from ..geometry.transforms import invert_rigid

#: half the width of the region searched sideways, in multiples of the depth (and baseline):
#: a cone wider than a half-space (past 90 degrees from the forward axis) is cut there
LATERAL_LIMIT = 20.0
#: what the scene's overlap mesh and the report use unless told otherwise
DEFAULT_DISTANCE_M = 1.0
DEFAULT_RAYS = 64
#: of each pair's planes, the ones that are not on the overlap's surface: the cuts between wedges
_WEDGE_CUTS = (0, 2, 3, 5)
_TOLERANCE = 1e-10  # of the region's size: a corner this far outside a half-space is on it


@dataclass
class Overlap:
    """The overlap of a pair's fields of view, in the first camera's OpenCV frame (metres)."""

    vertices: np.ndarray  # (n, 3) of its surface mesh
    faces: np.ndarray  # (m, 3) vertex indices: triangles of the outer surface (not the cuts between wedges), outward
    volume_m3: float  # 0 when the cameras see nothing in common up to the distance
    near_m: float | None  # the smallest depth along ``forward`` of a point both see; None: none within the distance
    distance_m: float
    origin: np.ndarray  # the midpoint of the two camera centres
    forward: np.ndarray  # unit: the pair's forward axis
    rays: int = 0  # outline rays of each cone

    def figures(self) -> dict:
        """What the panel and the report show: the volume (m^3), the near distance (m, None:
        no overlap within the distance), the distance it is cut at (m) and the rays per cone."""
        return {"volume_m3": self.volume_m3, "near_m": self.near_m, "distance_m": self.distance_m, "rays": self.rays}


def _wedges(rays: np.ndarray, camera_to_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cone's convex wedges as half-spaces ``[n, c]`` (keep ``n . x <= c``) in the frame,
    (wedges, 3, 4): the cut through the axis and ray a, the cone's surface through rays a and b,
    the cut through ray b and the axis; and each wedge's three directions (wedges, 3, 3)."""
    rotation, centre = camera_to_frame[:3, :3], camera_to_frame[:3, 3]
    a, b = rays, np.roll(rays, -1, axis=0)
    axis = np.broadcast_to([0.0, 0.0, 1.0], a.shape)
    # two rays in one (pulled to the valid region's edge), or a sliver of no volume
    keep = (np.linalg.norm(np.cross(a, b), axis=1) >= 1e-12) & (np.abs(np.einsum("ij,ij->i", axis, np.cross(a, b))) >= 1e-15)
    a, b, axis = a[keep], b[keep], axis[keep]
    inside = axis + a + b
    normals = np.stack([np.cross(axis, a), np.cross(a, b), np.cross(b, axis)], axis=1)
    normals *= np.where(np.einsum("wkx,wx->wk", normals, inside) > 0, -1.0, 1.0)[..., None]
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    normals = normals @ rotation.T
    planes = np.concatenate([normals, (normals @ centre)[..., None]], axis=2)
    return planes, np.stack([axis, a, b], axis=1) @ rotation.T


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of (..., 3) arrays, without its generic (and slow) axis handling."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _polyhedra(planes: np.ndarray, size: float):
    """Convex polyhedra, each the intersection of K half-spaces (planes: (P, K, 4)) in a region
    about ``size`` across: the planes as used, the corners as ``(polyhedron, triple)`` indices
    and points (C, 3), and the triples of planes (T, 3). Planes that coincide with an earlier
    one are left out (else a face would count twice)."""
    tolerance = _TOLERANCE * size
    planes = planes.copy()
    count = planes.shape[1]
    pairs = {pair: n for n, pair in enumerate(combinations(range(count), 2))}
    first, second = (np.array(side) for side in zip(*pairs))
    difference = np.abs(planes[:, first] - planes[:, second])
    same = difference[..., :3].max(axis=2) * size + difference[..., 3] <= 10 * tolerance
    repeated = np.zeros(planes.shape[:2], dtype=bool)
    for n, later in enumerate(second):
        repeated[:, later] |= same[:, n]
    planes[repeated] = [0.0, 0.0, 0.0, 1.0]  # always kept, on no corner
    normals, offsets = planes[:, :, :3], planes[:, :, 3]
    crossed = _cross(normals[:, first], normals[:, second])  # (P, pairs, 3)
    triples = np.array(list(combinations(range(count), 3)))
    a, b, c = triples.T
    c_bc, c_ca, c_ab = (crossed[:, [pairs[p] for p in zip(x, y)]] for x, y in ((b, c), (a, c), (a, b)))
    c_ca = -c_ca  # n_c x n_a = -(n_a x n_c)
    det = (normals[:, a] * c_bc).sum(axis=2)
    solvable = np.abs(det) > 1e-12
    corners = (offsets[:, a, None] * c_bc + offsets[:, b, None] * c_ca + offsets[:, c, None] * c_ab) \
        / np.where(solvable, det, 1.0)[..., None]
    outside = corners @ normals.transpose(0, 2, 1) - offsets[:, None, :]
    which = np.nonzero(solvable & (outside <= tolerance).all(axis=2))
    return planes, which, corners[which], triples


def _faces(planes, which, corners, triples):
    """The polyhedra's faces, each the corners on one plane in order, counter-clockwise seen
    from outside: as runs of (polyhedron, plane) keys with the points in order; and the
    polyhedra's volumes."""
    count = planes.shape[1]
    polyhedron = np.repeat(which[0], 3)
    plane = triples[which[1]].ravel()
    points = np.repeat(corners, 3, axis=0)
    key = polyhedron * count + plane
    faces = len(planes) * count
    how_many = np.bincount(key, minlength=faces)
    centre = np.stack([np.bincount(key, points[:, x], faces) for x in range(3)], axis=1) / np.maximum(how_many, 1)[:, None]
    normal = planes[:, :, :3].reshape(-1, 3)
    helper = np.where(np.abs(normal[:, :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = _cross(normal, helper)
    v = _cross(normal, u)
    relative = points - centre[key]
    angle = np.arctan2((relative * v[key]).sum(axis=1), (relative * u[key]).sum(axis=1))
    order = np.lexsort((angle, key))
    key, points, relative = key[order], points[order], relative[order]
    start = np.searchsorted(key, key)  # each run's first record
    following = np.arange(len(key)) + 1
    following[(following == len(key)) | (key[np.minimum(following, len(key) - 1)] != key)] = -1
    following = np.where(following < 0, start, following)
    doubled = (_cross(relative, relative[following]) * normal[key]).sum(axis=1)
    area = 0.5 * np.bincount(key, doubled, faces).reshape(len(planes), count)
    corner_count = np.maximum(np.bincount(which[0], minlength=len(planes)), 1)
    inner = np.stack([np.bincount(which[0], corners[:, x], len(planes)) for x in range(3)], axis=1) / corner_count[:, None]
    height = planes[:, :, 3] - (planes[:, :, :3] * inner[:, None]).sum(axis=2)
    volume = (area * height).sum(axis=1) / 3.0
    return key, start, points, how_many, volume


def pair_overlap(first_camera: dict, second_camera: dict, first_to_second: np.ndarray,
                 distance_m: float = DEFAULT_DISTANCE_M, count: int = DEFAULT_RAYS, path: str = "stereo pair",
                 mesh: bool = True) -> Overlap:
    """``overlap`` of two ``cameras[]`` entries (their JSON), from their own camera models."""
    from .camera_models import camera_model_from_json

    models = [camera_model_from_json(camera, f"{path}: camera {i}") for i, camera in enumerate((first_camera, second_camera))]
    return overlap(*models, first_to_second, distance_m, count, path, mesh)


def overlap(first_model, second_model, first_to_second: np.ndarray, distance_m: float, count: int = DEFAULT_RAYS,
            path: str = "stereo pair", mesh: bool = True) -> Overlap:
    """The overlap of two calibrated cameras' fields of view, in the first one's OpenCV frame:
    ``first_to_second`` is ``T_0->1`` (a point in camera 0's frame to camera 1's, metres),
    ``distance_m`` the depth it is cut at, ``count`` the outline rays of each cone. Without
    ``mesh``, the figures alone (no vertices or faces: a third less time)."""
    if not (np.isfinite(distance_m) and distance_m > 0):
        raise CalibrationError(f"the distance must be a positive number of metres, not {distance_m!r}", path)
    second_to_first = invert_rigid(np.asarray(first_to_second, dtype=np.float64))
    origin = 0.5 * second_to_first[:3, 3]
    axes = np.array([0.0, 0.0, 1.0]) + second_to_first[:3, 2]
    if np.linalg.norm(axes) < 1e-9:
        raise CalibrationError("the two cameras look in opposite directions: they see nothing in common", path)
    forward = axes / np.linalg.norm(axes)
    _pixels, first_rays = field_of_view.outline(first_model, count, f"{path}: camera 0")
    _pixels, second_rays = field_of_view.outline(second_model, count, f"{path}: camera 1")
    (first, first_directions), (second, second_directions) = _wedges(first_rays, np.eye(4)), _wedges(second_rays, second_to_first)
    baseline = float(np.linalg.norm(second_to_first[:3, 3]))
    size = max(distance_m, baseline)
    tolerance = _TOLERANCE * size
    empty = Overlap(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), 0.0, None, float(distance_m), origin, forward, count)
    if not len(first) or not len(second):  # an outline without wedges (a lens that sees a point)
        return empty
    limits = [np.append(forward, forward @ origin + distance_m), np.append(-forward, -(forward @ origin))]
    if min((first_directions @ forward).min(), (second_directions @ forward).min()) <= 1e-9:
        side = np.cross(forward, [1.0, 0.0, 0.0] if abs(forward[0]) < 0.9 else [0.0, 1.0, 0.0])
        side /= np.linalg.norm(side)
        for direction in (side, -side, np.cross(forward, side), -np.cross(forward, side)):
            limits.append(np.append(direction, direction @ origin + LATERAL_LIMIT * size))
    limits = np.array(limits)
    # each wedge within the depth limits, and which pairs of them may meet
    pieces = []
    for wedges in (first, second):
        stacked = np.concatenate([wedges, np.broadcast_to(limits, (len(wedges),) + limits.shape)], axis=1)
        _planes, (piece, _triple), corners, _triples = _polyhedra(stacked, size)
        padded = np.full((len(wedges), max(1, int(np.bincount(piece).max(initial=0))), 3), np.nan)
        padded[piece, np.arange(len(piece)) - np.searchsorted(piece, piece)] = corners
        pieces.append(padded)

    def apart(corners, wedges):  # (i, j): a plane of wedge j has every corner of piece i outside
        outside = np.einsum("itx,jkx->ijkt", corners, wedges[..., :3]) - wedges[None, :, :, 3, None]
        return (np.nan_to_num(outside, nan=np.inf).min(axis=3) > tolerance).any(axis=2)

    meet = ~apart(pieces[0], second) & ~apart(pieces[1], first).T
    i, j = np.nonzero(meet)
    if not len(i):
        return empty
    planes = np.concatenate([first[i], second[j], np.broadcast_to(limits, (len(i),) + limits.shape)], axis=1)
    planes, which, corners, triples = _polyhedra(planes, size)
    key, start, points, how_many, volumes = _faces(planes, which, corners, triples)
    solid = volumes > tolerance ** 3
    volume = float(volumes[solid].sum())
    if volume <= 0:
        return empty
    near = max(0.0, float(((corners[solid[which[0]]] - origin) @ forward).min()))
    if not mesh:
        return Overlap(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), volume, near, float(distance_m), origin, forward, count)
    outer = solid[key // planes.shape[1]] & ~np.isin(key % planes.shape[1], _WEDGE_CUTS)
    vertices, triangles = _surface(key, start, points, how_many, outer, size)
    return Overlap(vertices, triangles, volume, near, float(distance_m), origin, forward, count)


def _surface(key, start, points, how_many, outer, size: float) -> tuple[np.ndarray, np.ndarray]:
    """The triangles (fans from each face's first corner) of the ``outer`` faces: on a cone's
    surface or a depth limit (the cuts between wedges are inside), their vertices shared where
    they meet."""
    rank = np.arange(len(key)) - start
    fan = np.nonzero(outer & (rank >= 1) & (rank + 1 < how_many[key]))[0]
    corners = np.stack([start[fan], fan, fan + 1], axis=1)
    if not len(corners):
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    triangles = points[corners.ravel()]
    # one vertex for the points that agree to 1e-9 of the size: sorted by their rounded coordinates
    rounded = np.round(triangles / size, 9)
    order = np.lexsort(rounded.T)
    new = np.ones(len(order), dtype=bool)
    new[1:] = (rounded[order[1:]] != rounded[order[:-1]]).any(axis=1)
    ids = np.empty(len(order), dtype=np.int64)
    ids[order] = np.cumsum(new) - 1
    first = order[new]
    ids = ids.reshape(-1, 3)
    distinct = (ids[:, 0] != ids[:, 1]) & (ids[:, 1] != ids[:, 2]) & (ids[:, 0] != ids[:, 2])
    return triangles[first], ids[distinct]
