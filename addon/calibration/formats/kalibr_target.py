"""Kalibr calibration target YAML: AprilGrid and checkerboard.

AprilGrid::

    target_type: 'aprilgrid'
    tagCols: 6          # number of tags across
    tagRows: 6          # number of tags down
    tagSize: 0.088      # edge of one tag [m]
    tagSpacing: 0.3     # gap between tags, as a fraction of tagSize

Checkerboard::

    target_type: 'checkerboard'
    targetCols: 6           # inner corners across
    targetRows: 7           # inner corners down
    colSpacingMeters: 0.06  # square size across [m]
    rowSpacingMeters: 0.06  # square size down [m]

An AprilGrid has a small square of side ``tagSpacing * tagSize`` at every tag corner,
the outer ones included, so edge to edge it measures ``tagCols`` tags and ``tagCols + 1``
gaps: ``width = tagSize * (tagCols + (tagCols + 1) * tagSpacing)``. For the usual 6 x 6 grid
with spacing 0.3 that is 8.1 x tagSize (the manual: "measure and divide by 8.1").
"""

from __future__ import annotations

from dataclasses import dataclass

from ...errors import CalibrationError
from .common import Fields, load_mapping, yaml_float
from ..files import write_text_atomic

# Kalibr refuses smaller grids (ConfigReader: "int>=3").
MIN_COUNT = 3


@dataclass(frozen=True)
class AprilGrid:
    tag_cols: int
    tag_rows: int
    tag_size: float      # metres, edge to edge of one tag
    tag_spacing: float   # gap / tag_size

    @property
    def width(self) -> float:
        """Outer width [m], corner squares included."""
        return aprilgrid_extent(self.tag_cols, self.tag_size, self.tag_spacing)

    @property
    def height(self) -> float:
        """Outer height [m], corner squares included."""
        return aprilgrid_extent(self.tag_rows, self.tag_size, self.tag_spacing)


@dataclass(frozen=True)
class Checkerboard:
    target_cols: int     # inner corners across
    target_rows: int     # inner corners down
    col_spacing: float   # metres
    row_spacing: float   # metres


def aprilgrid_size_factor(tag_count: int, tag_spacing: float) -> float:
    """Outer extent of ``tag_count`` tags in units of tagSize: ``n + (n + 1) * spacing``."""
    return tag_count + (tag_count + 1) * tag_spacing


def aprilgrid_extent(tag_count: int, tag_size: float, tag_spacing: float) -> float:
    """Outer extent [m] of ``tag_count`` tags of ``tag_size`` with ``tag_spacing``."""
    return tag_size * aprilgrid_size_factor(tag_count, tag_spacing)


def aprilgrid_tag_size(total_width: float, tag_cols: int = 6, tag_spacing: float = 0.3) -> float:
    """tagSize [m] from the measured outer width of a printed or on-screen AprilGrid.

    Measure edge to edge across all ``tag_cols`` tags, the outer corner squares included
    (same unit as the result; metres for Kalibr).
    """
    if isinstance(tag_cols, bool) or not isinstance(tag_cols, int) or tag_cols < 1:
        raise CalibrationError(f"expected a positive whole number of tags, got {tag_cols!r}", "tagCols")
    if not tag_spacing >= 0.0:
        raise CalibrationError(f"must not be negative, got {tag_spacing!r}", "tagSpacing")
    if not total_width > 0.0:
        raise CalibrationError(f"the measured width must be positive, got {total_width!r}")
    return float(total_width) / aprilgrid_size_factor(tag_cols, tag_spacing)


def read_kalibr_target(source, *, file: str | None = None) -> AprilGrid | Checkerboard:
    """An AprilGrid or Checkerboard from Kalibr target YAML (text or path)."""
    data, fields = load_mapping(source, file)
    target_type = fields.string(fields.get(data, "target_type", ""), "target_type")
    if target_type == "aprilgrid":
        return AprilGrid(
            tag_cols=_count(fields, data, "tagCols"),
            tag_rows=_count(fields, data, "tagRows"),
            tag_size=_positive(fields, data, "tagSize"),
            tag_spacing=_positive(fields, data, "tagSpacing"),
        )
    if target_type == "checkerboard":
        return Checkerboard(
            target_cols=_count(fields, data, "targetCols"),
            target_rows=_count(fields, data, "targetRows"),
            col_spacing=_positive(fields, data, "colSpacingMeters"),
            row_spacing=_positive(fields, data, "rowSpacingMeters"),
        )
    raise fields.error(f"unsupported target type {target_type!r}; expected 'aprilgrid' or 'checkerboard'",
                       "target_type")


def _count(fields: Fields, data: dict, key: str) -> int:
    return fields.integer(fields.get(data, key, ""), key, MIN_COUNT)


def _positive(fields: Fields, data: dict, key: str) -> float:
    value = fields.number(fields.get(data, key, ""), key)
    if value <= 0.0:
        raise fields.error(f"must be positive, got {value!r}", key)
    return value


def write_kalibr_target(target: AprilGrid | Checkerboard) -> str:
    """Kalibr target YAML text (validated the same way reading is)."""
    text = _target_text(target)
    read_kalibr_target(text)  # one set of rules for both directions
    return text


def _target_text(target) -> str:
    if isinstance(target, AprilGrid):
        return "\n".join([
            "target_type: 'aprilgrid'",
            f"tagCols: {_int_text(target.tag_cols, 'tagCols')}",
            f"tagRows: {_int_text(target.tag_rows, 'tagRows')}",
            f"tagSize: {yaml_float(target.tag_size, 'tagSize')}  # edge of one tag [m]",
            f"tagSpacing: {yaml_float(target.tag_spacing, 'tagSpacing')}  # gap between tags / tagSize",
        ]) + "\n"
    if isinstance(target, Checkerboard):
        return "\n".join([
            "target_type: 'checkerboard'",
            f"targetCols: {_int_text(target.target_cols, 'targetCols')}  # inner corners",
            f"targetRows: {_int_text(target.target_rows, 'targetRows')}  # inner corners",
            f"colSpacingMeters: {yaml_float(target.col_spacing, 'colSpacingMeters')}",
            f"rowSpacingMeters: {yaml_float(target.row_spacing, 'rowSpacingMeters')}",
        ]) + "\n"
    raise TypeError(f"expected an AprilGrid or Checkerboard, got {type(target).__name__}")


def _int_text(value, path: str) -> str:
    if isinstance(value, bool) or not isinstance(value, int):
        raise CalibrationError(f"expected a whole number, got {value!r}", path)
    return str(value)


def load(path) -> AprilGrid | Checkerboard:
    """Read a Kalibr target YAML file."""
    return read_kalibr_target(path)


def dump(target: AprilGrid | Checkerboard, path) -> None:
    """Write a Kalibr target YAML file atomically."""
    write_text_atomic(path, write_kalibr_target(target))


__all__ = ["AprilGrid", "Checkerboard", "aprilgrid_size_factor", "aprilgrid_extent",
           "aprilgrid_tag_size", "read_kalibr_target", "write_kalibr_target", "load", "dump"]
