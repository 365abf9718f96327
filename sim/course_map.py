"""A top-down PNG of a course and the path driven on it, coloured by the class commanded."""

from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from profiles import Profile
from runtime.actuate import nearest_class
from sim.scene import Scene

SIZE_PX = 900
MARGIN_M = 3.0
BACKGROUND = (245, 245, 245)
OUTLINE = (90, 90, 90)
OBSTACLE = (60, 120, 60)
FAILURE = (0, 0, 220)
HELD = (160, 160, 160)
LEGEND_ROW_PX = 18
LEGEND_COLUMN_PX = 170


def class_colours(count: int) -> list[tuple[int, int, int]]:
    """One colour per class, blue for the rightmost through green to red for the leftmost."""
    ramp = cv2.applyColorMap(np.linspace(0, 255, count).astype(np.uint8)[:, None], cv2.COLORMAP_JET)[:, 0]
    return [tuple(int(c) for c in colour) for colour in ramp]


def class_of_commands(profile: Profile) -> Callable[[float, float, float], int | None]:
    """The class a command (steering, speed, sideways speed) drove, by the one rule for it
    (runtime/actuate.py); None for a hold (no speed at all), unless the profile has classes that
    turn on the spot, as goal's rotate, and the command turns."""
    turns_on_the_spot = any(f == 0 and s == 0 for f, s in zip(*profile.steering.speed_shares, strict=True))

    def class_of(steer_deg: float, speed_mps: float, lateral_mps: float) -> int | None:
        if speed_mps == 0 and lateral_mps == 0 and not (turns_on_the_spot and steer_deg != 0):
            return None
        return nearest_class(profile.steering, profile.actuation, steer_deg, speed_mps, lateral_mps)

    return class_of


def draw_course_map(
    scene: Scene,
    path: Sequence[Sequence[float]],
    profile: Profile,
    failure_at: tuple[float, float] | None,
    title: str,
    out: Path,
) -> None:
    """path: (x, y, commanded steering in degrees, speed in m/s, sideways speed in m/s) points, as
    the world's report holds them; written to out as PNG."""
    names = profile.steering.class_names
    legend_columns = 5
    legend_rows = -(-(len(names) + 1) // legend_columns)  # the classes and the hold
    points = np.concatenate([scene.track.points, *scene.outline])
    low, high = points.min(axis=0) - MARGIN_M, points.max(axis=0) + MARGIN_M
    scale = (SIZE_PX - 40) / float((high - low).max())
    top = 32 + legend_rows * LEGEND_ROW_PX
    height = int((high[1] - low[1]) * scale) + top + 10
    width = max(int((high[0] - low[0]) * scale) + 20, legend_columns * LEGEND_COLUMN_PX + 10)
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
    colours = class_colours(len(names))
    class_of = class_of_commands(profile)
    xy = px(np.array([point[:2] for point in path])) if path else np.zeros((0, 2), np.int32)
    for i in range(1, len(path)):
        drove = class_of(*path[i][2:5])
        colour = HELD if drove is None else colours[drove]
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
    for i, (name, colour) in enumerate(zip([*names, "held (no speed)"], [*colours, HELD], strict=True)):
        x0 = 10 + (i % legend_columns) * LEGEND_COLUMN_PX
        y0 = 32 + (i // legend_columns) * LEGEND_ROW_PX
        cv2.rectangle(image, (x0, y0), (x0 + 14, y0 + 14), colour, -1)
        cv2.putText(image, name, (x0 + 18, y0 + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    if not cv2.imwrite(str(out), image):
        raise OSError(f"could not write {out}")
