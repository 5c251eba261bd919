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
found by clipping with half-spaces. The wedges of one cone do not overlap, so the volumes add
up. The polyhedral cone differs from the lens's curved one by the chords between outline rays
(with 256 rays, a few parts in 10^5 of the volume).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import field_of_view
from .errors import CalibrationError
from .transforms import invert_rigid

#: half the width of the region searched sideways, in multiples of the depth (and baseline):
#: a cone wider than a half-space (past 90 degrees from the forward axis) is cut there
LATERAL_LIMIT = 20.0
_EPS = 1e-12


@dataclass
class Overlap:
    """The overlap of a pair's fields of view, in the first camera's OpenCV frame (metres)."""

    vertices: np.ndarray  # (n, 3) of its surface mesh
    faces: list[tuple[int, int, int]]  # triangles of the outer surface (the wedges' inner cuts left out)
    volume_m3: float  # 0 when the cameras see nothing in common up to the distance
    near_m: float | None  # the smallest depth along ``forward`` of a point both see; None: none within the distance
    distance_m: float
    origin: np.ndarray  # the midpoint of the two camera centres
    forward: np.ndarray  # unit: the pair's forward axis


def _plane(a: np.ndarray, b: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """The plane through the apex (origin) and rays a, b as (n, offset) with n . x <= offset on
    the side of ``inside``."""
    normal = np.cross(a, b)
    if normal @ inside > 0:
        normal = -normal
    return np.append(normal / np.linalg.norm(normal), 0.0)


def _wedges(rays: np.ndarray, camera_to_frame: np.ndarray) -> list[list[tuple[np.ndarray, bool]]]:
    """The cone's convex wedges as lists of (half-space in the frame, on the cone's surface?).
    The half-space ``[n, c]`` keeps ``n . x <= c``."""
    rotation, centre = camera_to_frame[:3, :3], camera_to_frame[:3, 3]
    axis = np.array([0.0, 0.0, 1.0])
    wedges = []
    for a, b in zip(rays, np.roll(rays, -1, axis=0)):
        if np.linalg.norm(np.cross(a, b)) < 1e-12 or abs(np.linalg.det(np.array([axis, a, b]))) < 1e-15:
            continue  # two rays in one (pulled to the valid region's edge), or a sliver of no volume
        inside = axis + a + b
        planes = [(_plane(axis, a, inside), False), (_plane(a, b, inside), True), (_plane(b, axis, inside), False)]
        moved = []
        for plane, surface in planes:
            normal = rotation @ plane[:3]
            moved.append((np.append(normal, normal @ centre), surface))
        wedges.append(moved)
    return wedges


def _box(centre: np.ndarray, half: float) -> list[tuple[np.ndarray, int]]:
    """A cube's faces as (vertices in order, label -1)."""
    signs = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]])
    corners = centre + half * signs
    loops = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (2, 3, 7, 6), (1, 2, 6, 5), (0, 4, 7, 3)]
    return [(corners[list(loop)], -1) for loop in loops]


def _clip(faces: list[tuple[np.ndarray, int]], plane: np.ndarray, label: int) -> list[tuple[np.ndarray, int]]:
    """A convex polyhedron (its faces: vertex loops with the label of the plane they lie on)
    cut by the half-space ``plane . [x, 1] <= 0``; the cut face gets ``label``."""
    normal, offset = plane[:3], plane[3]
    scale = max(1.0, max(float(np.abs(f).max()) for f, _ in faces)) if faces else 1.0
    tolerance = 1e-12 * scale
    kept, cut, capped = [], [], False
    for loop, face_label in faces:
        side = loop @ normal - offset
        if (side <= tolerance).all():
            kept.append((loop, face_label))
            cut.extend(loop[np.abs(side) <= tolerance])
            capped = capped or bool((np.abs(side) <= tolerance).all())  # a face on the plane is the cut
            continue
        if (side >= -tolerance).all():
            cut.extend(loop[np.abs(side) <= tolerance])
            continue
        out = []
        for i in range(len(loop)):
            p, q, sp, sq = loop[i], loop[(i + 1) % len(loop)], side[i], side[(i + 1) % len(loop)]
            if sp <= tolerance:
                out.append(p)
                if abs(sp) <= tolerance:
                    cut.append(p)
            if (sp < -tolerance and sq > tolerance) or (sp > tolerance and sq < -tolerance):
                crossing = p + (q - p) * (sp / (sp - sq))
                out.append(crossing)
                cut.append(crossing)
        if len(out) >= 3:
            kept.append((np.array(out), face_label))
    if len(cut) >= 3 and kept and not capped:
        points = _unique(np.array(cut), tolerance * 10)
        if len(points) >= 3:
            kept.append((_ordered_on_plane(points, normal), label))
    return kept if len(kept) >= 4 else []


def _unique(points: np.ndarray, tolerance: float) -> np.ndarray:
    keep = []
    for p in points:
        if all(np.abs(p - q).max() > tolerance for q in keep):
            keep.append(p)
    return np.array(keep)


def _ordered_on_plane(points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """``points`` of one plane in order around their centroid (outward: counter-clockwise seen
    from the side ``normal`` points to)."""
    centre = points.mean(axis=0)
    u = points[0] - centre
    u = u / max(np.linalg.norm(u), _EPS)
    v = np.cross(normal / np.linalg.norm(normal), u)
    angle = np.arctan2((points - centre) @ v, (points - centre) @ u)
    return points[np.argsort(angle)]


def _volume(faces: list[tuple[np.ndarray, int]]) -> float:
    """A convex polyhedron's volume: a pyramid on each face from an inner point."""
    inner = np.vstack([loop for loop, _ in faces]).mean(axis=0)
    total = 0.0
    for loop, _label in faces:
        doubled = np.cross(loop[1:-1] - loop[0], loop[2:] - loop[0]).sum(axis=0)  # twice the face's area vector
        area = 0.5 * np.linalg.norm(doubled)
        if area <= 0:
            continue
        height = abs((loop[0] - inner) @ (doubled / (2 * area)))
        total += area * height / 3.0
    return total


def overlap(first_model, second_model, first_to_second: np.ndarray, distance_m: float, count: int = 256,
            path: str = "stereo pair") -> Overlap:
    """The overlap of two calibrated cameras' fields of view, in the first one's OpenCV frame:
    ``first_to_second`` is ``T_0->1`` (a point in camera 0's frame to camera 1's, metres),
    ``distance_m`` the depth it is cut at, ``count`` the outline rays of each cone."""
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
    cones = (_wedges(first_rays, np.eye(4)), _wedges(second_rays, second_to_first))
    depth = [np.append(forward, forward @ origin + distance_m), np.append(-forward, -(forward @ origin))]
    baseline = float(np.linalg.norm(second_to_first[:3, 3]))
    start = _box(origin + forward * distance_m / 2, LATERAL_LIMIT * max(distance_m, baseline))
    for plane in depth:
        start = _clip(start, plane, -2)
    # each wedge of the first cone, then its intersection with each wedge of the second
    first_pieces = []
    for wedge in cones[0]:
        faces = start
        for plane, surface in wedge:
            faces = _clip(faces, plane, 1 if surface else 0) if faces else []
        if faces:
            first_pieces.append(faces)
    pieces = []
    for faces in first_pieces:
        corners = np.vstack([loop for loop, _ in faces])
        for wedge in cones[1]:
            if any((corners @ plane[:3] - plane[3] > 1e-12 * max(1.0, distance_m)).all() for plane, _ in wedge):
                continue  # a plane of this wedge has the whole piece outside: no intersection
            cut = faces
            for plane, surface in wedge:
                cut = _clip(cut, plane, 1 if surface else 0) if cut else []
            if cut:
                pieces.append(cut)
    volume = float(sum(_volume(p) for p in pieces))
    if not pieces or volume <= 0:
        return Overlap(np.zeros((0, 3)), [], 0.0, None, float(distance_m), origin, forward)
    corners = np.vstack([loop for faces in pieces for loop, _ in faces])
    near = max(0.0, float(((corners - origin) @ forward).min()))
    vertices, triangles = _surface(pieces)
    return Overlap(vertices, triangles, volume, near, float(distance_m), origin, forward)


def _surface(pieces) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """The triangles of the faces on a cone's surface or the depth cut (the cuts between
    wedges are inside), their vertices shared where they meet."""
    vertices: list[np.ndarray] = []
    index: dict[tuple, int] = {}
    scale = max(1e-9, max(float(np.abs(loop).max()) for faces in pieces for loop, _ in faces))

    def vertex(p):
        key = tuple(np.round(p / scale, 9))
        if key not in index:
            index[key] = len(vertices)
            vertices.append(p)
        return index[key]

    triangles = []
    for faces in pieces:
        for loop, label in faces:
            if label == 0:
                continue
            ids = [vertex(p) for p in loop]
            triangles.extend((ids[0], ids[i], ids[i + 1]) for i in range(1, len(ids) - 1)
                             if len({ids[0], ids[i], ids[i + 1]}) == 3)
    return np.array(vertices), triangles
