"""A top-down PNG of a course and the path driven on it, coloured by the steering class commanded."""

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from sim.scene import Scene

SIZE_PX = 900
MARGIN_M = 3.0
BACKGROUND = (245, 245, 245)
OUTLINE = (90, 90, 90)
OBSTACLE = (60, 120, 60)
FAILURE = (0, 0, 220)


def class_colours(count: int) -> list[tuple[int, int, int]]:
    """One colour per class, blue for the rightmost through green to red for the leftmost."""
    ramp = cv2.applyColorMap(np.linspace(0, 255, count).astype(np.uint8)[:, None], cv2.COLORMAP_JET)[:, 0]
    return [tuple(int(c) for c in colour) for colour in ramp]


def draw_course_map(
    scene: Scene,
    path: Sequence[tuple[float, float, float]],
    classes_deg: Sequence[float],
    failure_at: tuple[float, float] | None,
    title: str,
    out: Path,
) -> None:
    """path: (x, y, commanded steering in degrees) points; written to out as PNG."""
    points = np.concatenate([scene.track.points, *scene.outline])
    low, high = points.min(axis=0) - MARGIN_M, points.max(axis=0) + MARGIN_M
    scale = (SIZE_PX - 40) / float((high - low).max())
    height = int((high[1] - low[1]) * scale) + 60
    width = max(int((high[0] - low[0]) * scale) + 20, 700)  # room for the legend
    image = np.full((height, width, 3), BACKGROUND, np.uint8)

    def px(xy: np.ndarray) -> np.ndarray:
        # North up: image rows grow downwards.
        xy = np.atleast_2d(xy)
        return np.stack([(xy[:, 0] - low[0]) * scale + 10, height - 10 - (xy[:, 1] - low[1]) * scale], axis=1).astype(
            np.int32
        )

    for line in scene.outline:
        cv2.polylines(image, [px(np.asarray(line))], False, OUTLINE, 2, cv2.LINE_AA)
    if scene.kind == "trail":
        for x, y, radius in scene.obstacles:
            cv2.circle(image, tuple(px(np.array([x, y]))[0]), max(2, int(radius * scale)), OBSTACLE, -1, cv2.LINE_AA)
    colours = class_colours(len(classes_deg))
    table = np.asarray(classes_deg)
    xy = px(np.array([(x, y) for x, y, _ in path])) if path else np.zeros((0, 2), np.int32)
    for i in range(1, len(path)):
        colour = colours[int(np.abs(table - path[i][2]).argmin())]
        cv2.line(image, tuple(xy[i - 1]), tuple(xy[i]), colour, 3, cv2.LINE_AA)
    start = px(scene.track.points[0])[0]
    finish = px(scene.track.points[-1])[0]
    cv2.circle(image, tuple(start), 7, (0, 160, 0), 2, cv2.LINE_AA)
    cv2.rectangle(image, tuple(finish - 7), tuple(finish + 7), (0, 0, 0), 2)
    if failure_at is not None:
        centre = px(np.array(failure_at))[0]
        for arm in (np.array([10, 10]), np.array([10, -10])):
            cv2.line(image, tuple(centre - arm), tuple(centre + arm), FAILURE, 3)
    cv2.putText(image, title, (10, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    for i, (degrees, colour) in enumerate(zip(classes_deg, colours, strict=True)):
        x0 = 10 + i * 62
        cv2.rectangle(image, (x0, 32), (x0 + 14, 46), colour, -1)
        cv2.putText(image, f"{degrees:+g}", (x0 + 17, 45), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    if not cv2.imwrite(str(out), image):
        raise OSError(f"could not write {out}")
