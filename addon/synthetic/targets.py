"""Calibration targets as they are printed: the texture of a Kalibr AprilGrid or checkerboard and
the positions of its corners in the target frame.

The target frame is Kalibr's: the board is its z = 0 plane, x along the columns, y along the
rows (up on the print, tag 0 at the bottom left), z = x cross y out of the printed face.

- **AprilGrid** (``kalibr_create_target_pdf``): tag ``id = tagCols * row + col`` has its lower
  left corner at ``(col, row) * (1 + tagSpacing) * tagSize``; a tag is 10 x 10 bits of
  ``tagSize / 10``: a black border of 2 bits around the 6 x 6 code of tag36h11 (a set bit is
  white, the most significant bit at the top left of the print). A black square of side
  ``tagSpacing * tagSize`` sits at each corner of every tag, so that every tag corner is a
  saddle point like a checkerboard's. OpenCV's ``DICT_APRILTAG_36h11`` holds the same codes; its
  canonical marker is the printed tag turned by 180 degrees, and its detector (with
  ``markerBorderBits = 2``) finds them.
- **Checkerboard**: ``targetCols x targetRows`` inner corners, the first at the origin,
  ``colSpacingMeters`` / ``rowSpacingMeters`` apart; one more square than inner corners each
  way, the square at the lower left black.

A white margin surrounds the pattern (detectors need a light border). Textures are exact:
every edge falls on a texel boundary, so a renderer with nearest-texel lookup draws the edges
exactly where the corner positions say.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CalibrationError
from ..calibration.formats import kalibr_target
from ..calibration.formats.kalibr_target import AprilGrid, Checkerboard

#: bits across an AprilGrid tag: the 6 x 6 code and a black border of 2 bits on each side
TAG_BITS = 10
BORDER_BITS = 2


@dataclass(frozen=True)
class TargetLayout:
    """What a renderer and a detector need to know about a target."""

    target: AprilGrid | Checkerboard
    texture: np.ndarray  # uint8 (rows, cols), 0 black, 255 white; row 0 at the top of the print
    extent: tuple[float, float, float, float]  # (x0, y0, x1, y1) of the texture in the target frame [m]
    points: np.ndarray  # (N, 3) corner positions in the target frame [m], Kalibr's order

    @property
    def centre(self) -> np.ndarray:
        x0, y0, x1, y1 = self.extent
        return np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0, 0.0])

    @property
    def size(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.extent
        return x1 - x0, y1 - y0


def load(path) -> AprilGrid | Checkerboard:
    """A Kalibr target YAML; CalibrationError names the file and field of what is wrong."""
    return kalibr_target.load(path)


def layout(target: AprilGrid | Checkerboard) -> TargetLayout:
    if isinstance(target, AprilGrid):
        return _aprilgrid_layout(target)
    if isinstance(target, Checkerboard):
        return _checkerboard_layout(target)
    raise CalibrationError(f"not a calibration target: {type(target).__name__}")


# --------------------------------------------------------------------------------------------
# AprilGrid


def _texels_per_bit(spacing: float) -> int:
    """Texels per tag bit such that the gap (``spacing * 10`` bits) is a whole number of texels."""
    for n in range(1, 65):
        gap = spacing * TAG_BITS * n
        if abs(gap - round(gap)) < 1e-9 * max(1.0, gap):
            return n
    return 64  # the gap is then rounded to 1/64 of a bit


def aruco_dictionary():
    import cv2

    return cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)


def tag_count_limit() -> int:
    return int(aruco_dictionary().bytesList.shape[0])


def _aprilgrid_layout(grid: AprilGrid) -> TargetLayout:
    import cv2

    tags = grid.tag_cols * grid.tag_rows
    if tags > tag_count_limit():
        raise CalibrationError(f"{grid.tag_cols} x {grid.tag_rows} = {tags} tags, but tag36h11 has only "
                               f"{tag_count_limit()}", "tagCols")
    n = _texels_per_bit(grid.tag_spacing)
    bit = grid.tag_size / TAG_BITS  # metres per bit
    tag_px = TAG_BITS * n
    gap_px = int(round(grid.tag_spacing * TAG_BITS * n))
    pitch_px = tag_px + gap_px
    margin_px = gap_px + BORDER_BITS * n  # white beyond the outer corner squares
    width_px = grid.tag_cols * pitch_px + gap_px + 2 * margin_px
    height_px = grid.tag_rows * pitch_px + gap_px + 2 * margin_px
    # the print's x grows right, y grows up; texture rows grow down: row r is y = top - r
    canvas = np.full((height_px, width_px), 255, np.uint8)
    origin = margin_px + gap_px  # texels from the texture's left (and bottom) edge to tag 0's lower left corner
    dictionary = aruco_dictionary()
    for row in range(grid.tag_rows):
        for col in range(grid.tag_cols):
            tag_id = grid.tag_cols * row + col
            marker = cv2.aruco.generateImageMarker(dictionary, tag_id, TAG_BITS, borderBits=BORDER_BITS)
            marker = np.rot90(marker, 2)  # OpenCV's canonical marker -> Kalibr's print
            marker = np.repeat(np.repeat(marker, n, axis=0), n, axis=1)
            left = origin + col * pitch_px
            bottom = origin + row * pitch_px
            top_row = height_px - (bottom + tag_px)
            canvas[top_row:top_row + tag_px, left:left + tag_px] = marker
            for dx, dy in ((-gap_px, -gap_px), (tag_px, -gap_px), (tag_px, tag_px), (-gap_px, tag_px)):
                x, y = left + dx, bottom + dy  # lower left texel of a corner square
                r = height_px - (y + gap_px)
                canvas[r:r + gap_px, x:x + gap_px] = 0
    texel = bit / n
    extent = (-origin * texel, -origin * texel, (width_px - origin) * texel, (height_px - origin) * texel)
    return TargetLayout(grid, canvas, extent, aprilgrid_points(grid))


def aprilgrid_points(grid: AprilGrid) -> np.ndarray:
    """Every tag corner in Kalibr's order: point ``i`` of a ``2 tagRows x 2 tagCols`` grid of
    corners, row by row from the bottom (``i = (2 row + r) * 2 tagCols + 2 col + c``)."""
    pitch = grid.tag_size * (1.0 + grid.tag_spacing)
    cols = np.arange(2 * grid.tag_cols)
    rows = np.arange(2 * grid.tag_rows)
    x = (cols // 2) * pitch + (cols % 2) * grid.tag_size
    y = (rows // 2) * pitch + (rows % 2) * grid.tag_size
    xx, yy = np.meshgrid(x, y)
    return np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])


def aruco_object_points(grid: AprilGrid, tag_id: int) -> np.ndarray:
    """The (4, 3) target-frame corners of tag ``tag_id`` in the order OpenCV's ArUco detector
    gives them (its canonical marker's top left, top right, bottom right, bottom left: the print
    is that marker turned by 180 degrees)."""
    row, col = divmod(int(tag_id), grid.tag_cols)
    pitch = grid.tag_size * (1.0 + grid.tag_spacing)
    x, y, s = col * pitch, row * pitch, grid.tag_size
    return np.array([[x + s, y, 0.0], [x, y, 0.0], [x, y + s, 0.0], [x + s, y + s, 0.0]])


def aruco_detector(near: bool = False):
    """OpenCV's detector set up for Kalibr's tags (2-bit border: 10 cells across a tag). Each
    cell is sampled at 8 x 8 pixels and only its middle half read (OpenCV's defaults, 4 x 4 and
    the middle 3/4, are for markers of few cells): a tag of 10 cells has 2 to 4 pixels a cell
    in a calibration frame, and ArUco's corners lean outwards onto Kalibr's corner squares by a
    pixel or two, which shifts the cells' edges. Refine the corners with ``cv2.cornerSubPix``
    (each tag corner is a saddle point between the tag and its corner square).

    ``near``: keep candidates close to one another (OpenCV drops the smaller of two outlines
    whose corners are near, ``minMarkerDistanceRate``, ``minCornerDistanceRate``): on Kalibr's
    grid a tag's outline lies close to its corner squares' and its neighbours'."""
    import cv2

    parameters = cv2.aruco.DetectorParameters()
    parameters.markerBorderBits = BORDER_BITS
    parameters.perspectiveRemovePixelPerCell = 8
    parameters.perspectiveRemoveIgnoredMarginPerCell = 0.25
    if near:
        parameters.minMarkerDistanceRate = 0.0
        parameters.minCornerDistanceRate = 0.0
    return cv2.aruco.ArucoDetector(aruco_dictionary(), parameters)


#: what ``detect_tags`` scales a frame by before ArUco looks at it
DETECT_UPSAMPLE = 2
#: ``detect_tags``' options for counting corners as the SDK's calibrator finds them (the report's
#: coverage): on the SDK checks' 640 x 400 kannala-brandt4 recording (450 stereo frames) they
#: found 35304 and 30336 corners where sai-cli calibrate's detector found 46738 and 43973 (the
#: defaults: 14864 and 25224), and the coverage came within 0.031 of the SDK report's
REPORT_DETECTION = {"scale": 1.5, "near": True}


def detect_tags(gray: np.ndarray, scale: float = DETECT_UPSAMPLE, near: bool = False):
    """ArUco's tags in a grey frame: ``(corners, ids)`` as ``detectMarkers`` gives them (corners
    in the frame's OpenCV pixels), or ``([], None)``. The frame is scaled up twice (bicubic)
    first: on Kalibr's grids ArUco finds a tag's outline with its corner squares attached, and
    at twice the pixels the attachment is thinner against the tag. On a 480 x 300 fisheye
    recording (``tests/synthetic/test_record.py``) this found 145 of the tags a plain pass
    found 62 of (and no wrong ids); ``trajectory``'s detectability rule is measured with it.
    ``scale`` and ``near`` (``aruco_detector``) for other uses: the report's (``REPORT_DETECTION``)."""
    import cv2

    large = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC) if scale != 1 else gray
    corners, ids, _rejected = aruco_detector(near).detectMarkers(large)
    if ids is None or not len(ids):  # OpenCV 4 says None, OpenCV 5 an empty array
        return [], None
    # pixel centres: x_large + 0.5 = scale (x + 0.5)
    return [(np.asarray(quad, dtype=np.float32) + 0.5) / scale - 0.5 for quad in corners], ids


# --------------------------------------------------------------------------------------------
# checkerboard


def _checkerboard_layout(board: Checkerboard) -> TargetLayout:
    squares_x, squares_y = board.target_cols + 1, board.target_rows + 1
    margin = 1  # one white square around the board
    width, height = squares_x + 2 * margin, squares_y + 2 * margin
    canvas = np.full((height, width), 255, np.uint8)
    for sy in range(squares_y):
        for sx in range(squares_x):
            if (sx + sy) % 2 == 0:  # the lower left square black
                canvas[height - 1 - (margin + sy), margin + sx] = 0
    # the first inner corner is the origin: the board's lower left corner is one square below-left
    x0 = -(margin + 1) * board.col_spacing
    y0 = -(margin + 1) * board.row_spacing
    extent = (x0, y0, x0 + width * board.col_spacing, y0 + height * board.row_spacing)
    return TargetLayout(board, canvas, extent, checkerboard_points(board))


def checkerboard_points(board: Checkerboard) -> np.ndarray:
    """The inner corners, row by row from the bottom: ``i = row * targetCols + col``."""
    xx, yy = np.meshgrid(np.arange(board.target_cols) * board.col_spacing,
                         np.arange(board.target_rows) * board.row_spacing)
    return np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])
