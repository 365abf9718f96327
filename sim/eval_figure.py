"""One PNG per evaluation: the completion of every course, and the maps of those that failed.

A table of a hundred courses hides where they fail; the bars show how many fell short and by how
much, and the maps beside them show where, so one look tells a wall at one turn from failures
spread along the route.
"""

from pathlib import Path
from typing import Any

import cv2
import numpy as np

WIDTH_PX = 1200
CHART_PX = 260  # the bars' height at completion 1
MARGIN_PX = 50
THUMB_PX = 290  # each failed course's map, scaled to this width
THUMBS_PER_ROW = 4
MAX_THUMBS = 16
RESULT_COLOURS = {  # BGR
    "finished": (80, 160, 60),
    "collision": (40, 40, 210),
    "off_course": (30, 150, 230),
    "timeout": (160, 60, 150),
    "running": (120, 120, 120),
    "no_report": (0, 0, 0),
}
BLACK = (0, 0, 0)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def draw_summary_figure(summary: dict[str, Any], maps: Path, out: Path) -> None:
    """The figure of a `navrun eval` summary; the failed courses' maps are read from maps/seedN.png."""
    courses = summary["courses"]
    failed = [c for c in courses if c["result"] != "finished"]
    thumbs = [image for c in failed[:MAX_THUMBS] if (image := _thumb(maps / f"seed{c['seed']}.png")) is not None]
    rows = -(-len(thumbs) // THUMBS_PER_ROW)
    thumb_h = max((t.shape[0] for t in thumbs), default=0)
    chart_top = 60
    chart_bottom = chart_top + CHART_PX
    maps_top = chart_bottom + 70
    height = maps_top + rows * (thumb_h + 10) + (30 if len(failed) > len(thumbs) else 0) + 10
    image = np.full((height, WIDTH_PX, 3), 255, np.uint8)
    low, high = summary["mean_completion_95"]
    f_low, f_high = summary["finish_rate_95"]
    cv2.putText(image, f"{summary.get('label', summary['profile'])}, style {summary['style']}: mean completion "
                f"{summary['mean_completion']:.3f} ({low:.3f} to {high:.3f}), {summary['finished']}/{len(courses)} "
                f"finished ({f_low:.3f} to {f_high:.3f}), {summary['collisions']} collisions",
                (10, 25), FONT, 0.55, BLACK, 1, cv2.LINE_AA)  # fmt: skip
    _bars(image, courses, chart_top, chart_bottom)
    legend_x = MARGIN_PX
    for result, colour in RESULT_COLOURS.items():
        if any(c["result"] == result for c in courses):
            cv2.rectangle(image, (legend_x, 40), (legend_x + 12, 52), colour, -1)
            cv2.putText(image, result, (legend_x + 16, 51), FONT, 0.45, BLACK, 1, cv2.LINE_AA)
            legend_x += 130
    if failed:
        cv2.putText(image, f"where the {len(failed)} that did not finish ended (red cross):", (10, maps_top - 12),
                    FONT, 0.5, BLACK, 1, cv2.LINE_AA)  # fmt: skip
    for index, thumb in enumerate(thumbs):
        x = 10 + (index % THUMBS_PER_ROW) * (THUMB_PX + 8)
        y = maps_top + (index // THUMBS_PER_ROW) * (thumb_h + 10)
        image[y : y + thumb.shape[0], x : x + thumb.shape[1]] = thumb
    if len(failed) > len(thumbs):
        rest = ", ".join(str(c["seed"]) for c in failed[len(thumbs) :])
        cv2.putText(image, f"and seeds {rest} (their maps are beside this figure)", (10, height - 15), FONT, 0.45,
                    BLACK, 1, cv2.LINE_AA)  # fmt: skip
    if not cv2.imwrite(str(out), image):
        raise OSError(f"could not write {out}")


def _bars(image: np.ndarray, courses: list[dict[str, Any]], top: int, bottom: int) -> None:
    """Completion per course in seed order, with an axis at 0, 0.5 and 1."""
    left, right = MARGIN_PX, WIDTH_PX - 10
    for level in (0.0, 0.5, 1.0):
        y = round(bottom - level * (bottom - top))
        cv2.line(image, (left, y), (right, y), (200, 200, 200), 1)
        cv2.putText(image, f"{level:.1f}", (8, y + 4), FONT, 0.4, BLACK, 1, cv2.LINE_AA)
    step = (right - left) / max(1, len(courses))
    for index, course in enumerate(courses):
        x0 = round(left + index * step)
        x1 = max(x0 + 1, round(left + (index + 1) * step) - (1 if step > 3 else 0))
        y = round(bottom - course["completion"] * (bottom - top))
        cv2.rectangle(image, (x0, min(y, bottom - 1)), (x1 - 1, bottom), RESULT_COLOURS[course["result"]], -1)
    label_every = max(1, round(40 / step))  # seed numbers at least 40 px apart
    for index in range(0, len(courses), label_every):
        x = round(left + (index + 0.5) * step)
        cv2.putText(image, str(courses[index]["seed"]), (x - 8, bottom + 16), FONT, 0.38, BLACK, 1, cv2.LINE_AA)
    cv2.putText(image, "completion per course, by seed", (left, bottom + 36), FONT, 0.45, BLACK, 1, cv2.LINE_AA)


def _thumb(path: Path) -> np.ndarray | None:
    course_map = cv2.imread(str(path))
    if course_map is None:  # a course that left no report has no map
        return None
    scale = THUMB_PX / course_map.shape[1]
    return cv2.resize(course_map, (THUMB_PX, max(1, round(course_map.shape[0] * scale))), interpolation=cv2.INTER_AREA)
