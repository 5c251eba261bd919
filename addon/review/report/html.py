"""The report's page: one self-contained HTML file (figures embedded as PNG data URIs, no script,
no external resource), readable offline and printable (a print stylesheet).

Every number shown carries ``data-key`` (its path in the JSON report, ``rig.baseline_mm``) and
``data-value`` (the full value), so that a test, or a reviewer's script, can read the page back.
"""

from __future__ import annotations

import base64
import html
import json
import math
from dataclasses import dataclass
from typing import Any, Sequence


@dataclass(frozen=True)
class Figure:
    """One picture of the page: PNG bytes, a title, a caption, and what made it."""

    key: str
    title: str
    png: bytes
    caption: str = ""


STYLE = """
:root { --ink: #1d1f21; --muted: #5b6168; --line: #d5d8dc; --pass: #1e7b34; --fail: #b3261e; --warn: #8a5300; --none: #6b6f76; }
* { box-sizing: border-box; }
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; color: var(--ink);
       margin: 0 auto; max-width: 1100px; padding: 16px 24px 48px; background: #fff; }
h1 { font-size: 22px; margin: 8px 0 4px; }
h2 { font-size: 18px; margin: 28px 0 8px; border-bottom: 2px solid var(--line); padding-bottom: 4px; }
h3 { font-size: 15px; margin: 18px 0 6px; }
.made-by, .caption .made-by { color: var(--muted); font-size: 12px; }
code, .num, pre { font-family: "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 12.5px; }
.verdict { margin: 12px 0; padding: 10px 14px; border-radius: 6px; color: #fff; font-weight: 600; font-size: 16px; }
.verdict.pass { background: var(--pass); } .verdict.fail { background: var(--fail); } .verdict.none { background: var(--none); }
.verdict.pass.warn { background: var(--warn); }
.verdict small { display: block; font-weight: 400; font-size: 13px; opacity: 0.95; }
table { border-collapse: collapse; margin: 6px 0 10px; }
th, td { border: 1px solid var(--line); padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: #f3f4f6; font-weight: 600; }
td.num { text-align: right; white-space: nowrap; }
td.pass { color: var(--pass); font-weight: 600; } td.fail { color: var(--fail); font-weight: 600; }
table.matrix td { border: none; padding: 0 6px; text-align: right; }
table.matrix { border-left: 2px solid var(--ink); border-right: 2px solid var(--ink); margin: 2px 0; }
.transforms { display: flex; flex-wrap: wrap; gap: 12px 28px; }
.transform { min-width: 300px; }
figure { margin: 10px 0 14px; display: inline-block; vertical-align: top; max-width: 100%; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--line); display: block; }
figcaption { font-size: 12.5px; max-width: 660px; }
nav { font-size: 13px; } nav a { margin-right: 12px; }
.note { color: var(--muted); }
@media print {
  body { max-width: none; padding: 0; font-size: 10.5pt; }
  nav { display: none; }
  h2 { break-after: avoid; }
  section.camera, section#rig, section#changes { break-before: page; }
  figure, table, .transform { break-inside: avoid; }
  .verdict { -webkit-print-color-adjust: exact; print-color-adjust: exact; }
  a { color: inherit; text-decoration: none; }
}
"""


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _format(value: Any, digits: int) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "pass" if value else "FAIL"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return f"{value:.{digits}f}"
    return str(value)


def number(key: str, value: Any, digits: int = 3, unit: str = "") -> str:
    """A table cell holding one number of the report, readable back by ``data-key``."""
    data = json.dumps(value) if not isinstance(value, str) else value
    classes = "num"
    if isinstance(value, bool):
        classes += " pass" if value else " fail"
    text = _format(value, digits) + (f" {unit}" if unit and value is not None else "")
    return f'<td class="{classes}" data-key="{_e(key)}" data-value="{_e(data)}">{_e(text)}</td>'


def _matrix(key: str, matrix: Sequence[Sequence[float]]) -> str:
    rows = "".join("<tr>" + "".join(number(f"{key}[{i}][{j}]", float(v), 6) for j, v in enumerate(row)) + "</tr>"
                   for i, row in enumerate(matrix))
    return f'<table class="matrix">{rows}</table>'


def _transform(key: str, title: str, transform: dict, origin_label: str = "") -> str:
    axis = ", ".join(f"{v:+.4f}" for v in transform["rotation_axis"])
    parts = [f'<div class="transform"><h3>{_e(title)}</h3>', _matrix(f"{key}.matrix", transform["matrix"]),
             "<table>",
             f"<tr><th>rotation</th>{number(f'{key}.rotation_degrees', transform['rotation_degrees'], 4, 'deg')}"
             f'<td class="num">axis ({_e(axis)})</td></tr>',
             "<tr><th>translation</th>" + "".join(number(f"{key}.translation_mm[{i}]", v, 3, "mm")
                                                   for i, v in enumerate(transform["translation_mm"])) + "</tr>"]
    if origin_label:
        parts.append(f"<tr><th>{_e(origin_label)}</th>" + "".join(
            number(f"{key}.origin_in_source_mm[{i}]", v, 3, "mm") for i, v in enumerate(transform["origin_in_source_mm"]))
            + "</tr>")
    parts.append("</table></div>")
    return "".join(parts)


def _figure(figure: Figure, made_by: str) -> str:
    data = base64.b64encode(figure.png).decode("ascii")
    caption = f"<b>{_e(figure.title)}</b>" + (f". {_e(figure.caption)}" if figure.caption else "")
    return (f'<figure id="fig-{_e(figure.key)}"><img alt="{_e(figure.title)}" src="data:image/png;base64,{data}">'
            f'<figcaption>{caption}<br><span class="made-by">made by <code>{_e(made_by)}</code></span>'
            "</figcaption></figure>")


def _verdict(report: dict) -> str:
    """The banner at the top: the changes against the base and the stereo check, together."""
    changes = report.get("changes")
    stereo = report.get("stereo_check") or {}
    stereo_passed = stereo.get("passed")
    sdk = report.get("sdk_report") or {}
    sdk_passed = sdk.get("passed")
    if changes is None and stereo_passed is None and sdk_passed is None:
        return ('<div class="verdict none" data-key="passed" data-value="true">No base calibration: nothing to '
                "check<small>give <code>--base</code> (the as-designed CAD export, last month's calibration) to "
                "check the changes against the manual's limits</small></div>")
    heads, details = [], []
    if changes is not None:
        heads.append(("PASS" if changes["passed"] else "FAIL") + f" against {_e(changes['base'])}")
        details.append("every camera's imuToCamera and the stereo extrinsic within the limits" if changes["passed"]
                       else f"out of the limits: {_e('; '.join(changes['failed']))}")
    if stereo_passed is not None:
        if changes is None:
            heads.append("PASS" if stereo_passed else "FAIL")
        heads.append("stereo check " + ("passed" if stereo_passed else "FAILED"))
        rms = (stereo.get("numbers") or {}).get("vertical_disparity_rms_px")
        threshold = (stereo.get("numbers") or {}).get("threshold_px")
        if isinstance(rms, (int, float)) and isinstance(threshold, (int, float)):
            details.append(f"vertical disparity RMS {rms:.3f} px, threshold {threshold:g} px")
    if sdk_passed is not None:
        if not heads:
            heads.append("No base calibration")
        required = (report.get("verdicts") or {}).get("passed_requires") == "manual and sdk_report"
        heads.append("SDK report checks " + ("PASS" if sdk_passed else "FAIL")
                     + ("" if required else " (shown beside, not the verdict)"))
        failed = (sdk.get("extrinsics") or {}).get("failed", []) + [
            f"{c['name']} coverage {c['bucketsCoverage']:.2f}, not >= {c['threshold']:.2f}"
            for c in sdk.get("coverage") or () if not c["passed"]]
        if failed:
            details.append("SDK report: " + _e("; ".join(failed)))
    passed = bool(report["passed"])
    # a verdict that passes beside SDK checks that failed is amber, not green: a reviewer sees at
    # a glance that something on the page did not pass, though the verdict does
    warn = " warn" if passed and sdk_passed is False else ""
    return (f'<div class="verdict {"pass" if passed else "fail"}{warn}" data-key="passed" '
            f'data-value="{"true" if passed else "false"}">{"; ".join(heads)}'
            f"<small>{'; '.join(details)}</small></div>")


def _limits_text(check: dict) -> str:
    if not check["limits"]:
        return '<span class="note">no limit (the manual gives none; see the options)</span>'
    return "; ".join(f"&lt; {limit['limit']:.3f} ({_e(limit['source'])})" for limit in check["limits"])


def _check_cell(key: str, check: dict) -> str:
    if not check["checked"]:
        return f'<td class="note" data-key="{_e(key)}.passed" data-value="true">not checked</td>'
    return number(key + ".passed", check["passed"])


def _changes(changes: dict) -> str:
    rows = []
    for group, entries in (("cameras", changes["cameras"]), ("pairs", changes["pairs"])):
        for i, entry in enumerate(entries):
            key = f"changes.{group}[{i}]"
            rotation, translation = entry["rotation_degrees"], entry["translation_mm"]
            rows.append(
                f"<tr><th>{_e(entry['name'])} <span class='note'>{_e(entry['what'])}</span></th>"
                f"{number(key + '.rotation_degrees.value', rotation['value'], 4, 'deg')}"
                f"<td>{_limits_text(rotation)}</td>{_check_cell(key + '.rotation_degrees', rotation)}"
                f"{number(key + '.translation_mm.value', translation['value'], 3, 'mm')}"
                f"<td>{_limits_text(translation)}</td>{_check_cell(key + '.translation_mm', translation)}"
                + (number(key + ".passed", entry["passed"]) if rotation["checked"] or translation["checked"]
                   else f'<td class="note" data-key="{_e(key)}.passed" data-value="true">not checked</td>')
                + "</tr>")
    pair_rows = "".join(
        f"<tr><th>{_e(p['name'])}</th>{number(f'changes.pairs[{i}].baseline_change_mm', p['baseline_change_mm'], 3, 'mm')}"
        f"{number(f'changes.pairs[{i}].vergence_change_degrees', p['vergence_change_degrees'], 4, 'deg')}</tr>"
        for i, p in enumerate(changes["pairs"]))
    indoor = " (indoor limits)" if changes["indoor"] else ""
    out = [f'<section id="changes"><h2>Changes against {_e(changes["base"])}{indoor}</h2>',
           "<p class='note'>Rotation: the angle of <code>R · R_base^T</code>. Translation: for a camera, how far its "
           "centre moved in the IMU frame (the lever arm the manual's 5 % refers to); for the pair, the change of "
           "<code>T_0-&gt;1</code>'s translation. Limits are strict (&lt;), as the manual's \"less than\".</p>",
           "<table><tr><th></th><th>rotation</th><th>limits</th><th></th><th>translation</th><th>limits</th><th></th>"
           "<th>verdict</th></tr>", *rows, "</table>"]
    if pair_rows:
        out += ["<table><tr><th></th><th>baseline change</th><th>vergence change</th></tr>", pair_rows, "</table>"]
    out.append("</section>")
    return "".join(out)


def _sdk_report(sdk: dict) -> str:
    """The SDK calibration report's checks, beside the manual's."""
    verdict = sdk["passed"]
    out = ['<section id="sdk-report"><h2>SDK report checks</h2>',
           f"<p>The checks of the {_e(sdk['source'])}, computed as it computes them: "
           + (number("sdk_report.passed", verdict) if verdict is not None else "<span class='note'>nothing to check</span>")
           .replace("<td", "<span").replace("</td>", "</span>") + "</p>",
           "<p class='note'>Per camera: how far its centre moved in IMU coordinates, against "
           "<code>imu_max_rel_position_change</code> of its base distance from the IMU, and the angle "
           "arccos((trace(R R_base^T) - 1) / 2) against <code>camera_max_angle_change_degrees</code>. Per pair i &lt; j: "
           "the change of the translation of <code>cam1ToCam0 = imuToCamera_i . imuToCamera_j^-1</code> (camera j's centre in "
           "camera i's frame) against <code>camera_max_rel_position_change</code> of the base baseline, and its angle. "
           "Limits are strict (&lt;). Not computed: " + _e("; ".join(sdk["not_computed"])) + ".</p>"]
    extrinsics = sdk["extrinsics"]
    if extrinsics is not None:
        out.append("<table><tr><th></th><th>check</th><th>change</th><th>threshold</th><th>verdict</th></tr>")
        for i, entry in enumerate(extrinsics["pairs"]):
            key = f"sdk_report.extrinsics.pairs[{i}]"
            if "distance_mm" in entry:
                cells = (f"<td>position</td>{number(key + '.distance_mm', entry['distance_mm'], 3, 'mm')}"
                         f"{number(key + '.threshold_mm', entry['threshold_mm'], 3, 'mm')}")
            else:
                cells = (f"<td>angle</td>{number(key + '.angle_degrees', entry['angle_degrees'], 4, 'deg')}"
                         f"{number(key + '.threshold_degrees', entry['threshold_degrees'], 4, 'deg')}")
            out.append(f"<tr><th>{_e(entry['name'])} <span class='note'>{_e(entry['what'])}</span></th>{cells}"
                       f"{number(key + '.passed', entry['passed'])}</tr>")
        out.append("</table>")
    if sdk["coverage"]:
        out.append("<p>Coverage: " + ", ".join(
            f"{_e(c['name'])} {c['bucketsCoverage']:.2f} ({'pass' if c['passed'] else 'FAIL'} at {c['threshold']:.2f})"
            for c in sdk["coverage"]) + " (<a href='#images'>images</a>).</p>")
    out.append("</section>")
    return "".join(out)


def _rig(report: dict, figures: Sequence[Figure], made_by: str) -> str:
    rig = report["rig"]
    out = ['<section id="rig"><h2>The rig</h2>']
    out += [_figure(f, made_by) for f in figures]
    if rig.get("no_picture"):
        out.append(f"<p class='note'>No picture of the rig: {_e(rig['no_picture'])}.</p>")
    out.append("<table>")
    out.append(f"<tr><th>cameras</th>{number('rig.cameras', rig['cameras'])}</tr>")
    if rig["baseline_mm"] is not None:
        out.append(f"<tr><th>baseline (|t| of T_0-&gt;1)</th>{number('rig.baseline_mm', rig['baseline_mm'], 3, 'mm')}</tr>")
        out.append(f"<tr><th>vergence (cam0 Z vs cam1 Z, IMU frame)</th>"
                   f"{number('rig.vergence_degrees', rig['vergence_degrees'], 4, 'deg')}</tr>")
    overlap = rig.get("overlap")
    if overlap is not None:
        within = f"within {overlap['distance_m']:g} m, {overlap['rays']} rays a cone"
        out.append(f"<tr><th>stereo overlap volume (both cameras see it, {_e(within)})</th>"
                   f"{number('rig.overlap.volume_m3', overlap['volume_m3'], 4, 'm³')}</tr>")
        out.append(f"<tr><th>overlap starts at (depth from the cameras' midpoint)</th>"
                   f"{number('rig.overlap.near_m', overlap['near_m'], 4, 'm')}</tr>")
        out.append(f"<tr><th>overlap cut at</th>{number('rig.overlap.distance_m', overlap['distance_m'], 3, 'm')}</tr>")
        out.append(f"<tr><th>overlap outline rays per camera</th>{number('rig.overlap.rays', overlap['rays'])}</tr>")
    out.append("</table><div class='transforms'>")
    if rig["T_0_to_1"] is not None:
        out.append(_transform("rig.T_0_to_1", "T_0->1 (cam0 to cam1)", rig["T_0_to_1"], "cam0 centre in cam1"))
    for i, camera in enumerate(report["cameras"]):
        out.append(_transform(f"cameras[{i}].imu_to_camera", f"imuToCamera, {camera['name']}", camera["imu_to_camera"],
                              "camera centre in IMU"))
    if rig["imu_to_output"] is not None:
        out.append(_transform("rig.imu_to_output", "imuToOutput", rig["imu_to_output"], "output origin in IMU"))
        axes = rig.get("output_axes")
        if axes is not None:
            out.append("<table><tr><th>output X (forward) from cam0 Z</th>"
                       f"{number('rig.output_axes.forward_to_camera_z_deg', axes['forward_to_camera_z_deg'], 3, 'deg')}"
                       "</tr><tr><th>output Z (down) from cam0 Y</th>"
                       f"{number('rig.output_axes.down_to_camera_y_deg', axes['down_to_camera_y_deg'], 3, 'deg')}"
                       "</tr></table>")
    else:
        out.append("<div class='transform'><h3>imuToOutput</h3><p class='note'>none: the SDK reports IMU poses "
                   "(or the primary camera's, with <code>outputCameraPose: true</code> in vio_config.yaml)</p></div>")
    out.append("</div></section>")
    return "".join(out)


def _camera(i: int, camera: dict, figures: Sequence[Figure], made_by: str) -> str:
    key = f"cameras[{i}]"
    fov = camera["field_of_view"]
    coefficients = "".join(number(f"{key}.coefficients[{j}]", float(v), 8) for j, v in enumerate(camera["coefficients"]))
    limited = [name for name, flag in fov["limited_by_valid_region"].items() if flag]
    out = [f'<section class="camera" id="{_e(camera["name"])}"><h2>{_e(camera["name"])}: {_e(camera["model"])}</h2>',
           "<table>",
           f"<tr><th>model</th><td data-key='{key}.model' data-value='{_e(camera['model'])}'>{_e(camera['model'])}</td></tr>",
           f"<tr><th>image</th>{number(key + '.image_width', camera['image_width'])}"
           f"{number(key + '.image_height', camera['image_height'])}</tr>",
           f"<tr><th>focal length fx, fy</th>{number(key + '.fx', camera['fx'], 4, 'px')}{number(key + '.fy', camera['fy'], 4, 'px')}</tr>",
           f"<tr><th>principal point cx, cy</th>{number(key + '.cx', camera['cx'], 4, 'px')}{number(key + '.cy', camera['cy'], 4, 'px')}</tr>",
           f"<tr><th>coefficients</th>{coefficients or '<td class=note>none</td>'}</tr>",
           "</table><h3>Field of view</h3><table>",
           f"<tr><th>horizontal</th>{number(key + '.field_of_view.horizontal_degrees', fov['horizontal_degrees'], 2, 'deg')}</tr>",
           f"<tr><th>vertical</th>{number(key + '.field_of_view.vertical_degrees', fov['vertical_degrees'], 2, 'deg')}</tr>",
           f"<tr><th>diagonal</th>{number(key + '.field_of_view.diagonal_degrees', fov['diagonal_degrees'], 2, 'deg')}</tr>",
           f"<tr><th>widest ray of the image, doubled</th>"
           f"{number(key + '.field_of_view.widest_field_degrees', fov['widest_field_degrees'], 2, 'deg')}</tr>",
           f"<tr><th>the lens's valid field (camera model)</th>"
           f"{number(key + '.field_of_view.valid_field_degrees', fov['valid_field_degrees'], 2, 'deg')}</tr>",
           "</table>",
           f"<p data-key='{key}.field_of_view.valid_region'>Valid region: {_e(fov['valid_region'])}.</p>",
           "<p class='note'>Horizontal: from the left image edge to the right one along the principal point's row; "
           "vertical: top to bottom along its column; diagonal: top-left to bottom-right corner; at pixel edges, "
           "the angle swept through the optical axis."
           + (f" Limited by the valid region (an edge has no ray): {_e(', '.join(limited))}." if limited else "")
           + "</p>"]
    distortion = camera["distortion"]
    if distortion["max_px"] is not None:
        out.append("<table><tr><th>displacement from the pinhole part</th><th>max</th><th>mean</th></tr><tr><td></td>"
                   f"{number(key + '.distortion.max_px', distortion['max_px'], 2, 'px')}"
                   f"{number(key + '.distortion.mean_px', distortion['mean_px'], 2, 'px')}</tr></table>")
    out += [_figure(f, made_by) for f in figures]
    out.append("</section>")
    return "".join(out)


def _images(report: dict, figures: Sequence[Figure], made_by: str) -> str:
    images = report["images"]
    out = ['<section id="images"><h2>Images</h2><table><tr><th>file</th><th>camera</th><th>size</th>'
           "<th>target corners found</th></tr>"]
    for i, item in enumerate(images["images"]):
        out.append(f"<tr><td>{_e(item['file'])}</td>{number(f'images.images[{i}].camera', item['camera'])}"
                   f"<td class='num'>{item['width']} x {item['height']}</td>"
                   f"{number(f'images.images[{i}].corners', item['corners'])}</tr>")
    out.append("</table>")
    if images["coverage"]:
        out.append("<h3>Target-corner coverage (SDK report)</h3><table><tr><th>figure</th><th>frames with the "
                   "target</th><th>corners</th><th>full buckets</th><th>of buckets</th><th>coverage</th>"
                   "<th>threshold</th><th>verdict</th></tr>")
        for name, cover in images["coverage"].items():
            key = f"images.coverage.{name}"
            out.append(f"<tr><th>{_e(name)}</th>{number(key + '.frames_with_target', cover['frames_with_target'])}"
                       f"{number(key + '.corners', cover['corners'])}{number(key + '.fullBuckets', cover['fullBuckets'])}"
                       f"{number(key + '.buckets', cover['buckets'])}"
                       f"{number(key + '.bucketsCoverage', cover['bucketsCoverage'], 3)}"
                       f"{number(key + '.threshold', cover['threshold'], 2)}{number(key + '.passed', cover['passed'])}</tr>")
        out.append("</table><p class='note'>The Spectacular AI SDK calibration report's measure: camera 0's image "
                   "cut into 10 rows of buckets and round(w / h &times; 10) columns (every camera on that grid, as "
                   "the report does); a bucket is full at 30 corners for one camera, 20 for a pair; the coverage is "
                   "the fraction of full buckets, passing at 0.8 (one camera) and 0.7 (a pair). <code>camI-camJ</code>: "
                   "the corners both cameras saw in one frame (images whose names differ only in "
                   "<code>camN</code>), where camera J saw them. Corners: AprilTag 36h11 corners, or the inner "
                   "corners of the checkerboard given with <code>--target</code>.</p>")
    else:
        out.append("<p class='note'>No images: no coverage.</p>")
    out += [_figure(f, made_by) for f in figures]
    out.append("</section>")
    return "".join(out)


def _stereo(stereo: dict, figures: Sequence[Figure], made_by: str) -> str:
    out = ['<section id="stereo"><h2>Stereo check</h2>']
    numbers = stereo.get("numbers", {})
    if numbers:
        out.append("<table>")
        for name, value in numbers.items():
            out.append(f"<tr><th>{_e(name)}</th>{number(f'stereo_check.numbers.{name}', value, 3)}</tr>")
        out.append("</table>")
    out += [_figure(f, stereo.get("made_by") or made_by) for f in figures]
    out.append("</section>")
    return "".join(out)


def render(report: dict, figures: dict[str, Sequence[Figure]]) -> str:
    """The page. ``figures`` by section: ``"rig"``, ``"cam0"``, ``"cam1"``, ..., ``"images"``,
    ``"stereo"``."""
    made_by = report["made_by"]["text"]
    title = f"Calibration report: {report['calibration']}"
    sections = [f"<header><h1>{_e(title)}</h1>", _verdict(report),
                f"<div class='made-by'>made by <code>{_e(made_by)}</code>, {_e(report['made_by']['time'])}</div>",
                "<nav>" + "".join(f"<a href='#{_e(a)}'>{_e(t)}</a>" for a, t in
                                  ([("changes", "changes")] if report["changes"] else [])
                                  + ([("sdk-report", "SDK report checks")]
                                     if (report.get("sdk_report") or {}).get("passed") is not None else [])
                                  + [("rig", "rig")]
                                  + [(c["name"], c["name"]) for c in report["cameras"]]
                                  + ([("images", "images")] if report["images"] else [])
                                  + ([("stereo", "stereo check")] if report.get("stereo_check") else [])) + "</nav>",
                "</header><main>"]
    if report["changes"] is not None:
        sections.append(_changes(report["changes"]))
    if report.get("sdk_report") and report["sdk_report"]["passed"] is not None:
        sections.append(_sdk_report(report["sdk_report"]))
    sections.append(_rig(report, figures.get("rig", ()), made_by))
    for i, camera in enumerate(report["cameras"]):
        sections.append(_camera(i, camera, figures.get(camera["name"], ()), made_by))
    if report["images"] is not None:
        sections.append(_images(report, figures.get("images", ()), made_by))
    if report.get("stereo_check"):
        sections.append(_stereo(report["stereo_check"], figures.get("stereo", ()), made_by))
    sections.append("</main>")
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{_e(title)}</title><style>{STYLE}</style></head><body>"
            + "".join(sections) + "</body></html>\n")
