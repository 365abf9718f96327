"""A simulated event camera: events from the log-intensity changes between rendered frames.

The pixel model follows ESIM (Rebecq, Gehrig and Scaramuzza, "ESIM: an Open Event Camera
Simulator", CoRL 2018): each pixel keeps the log intensity at its last event, and fires an event
each time the log intensity moves a contrast threshold C away from it, with the time of each
crossing interpolated linearly between the two frames around it. From v2e (Hu, Liu and Delbruck,
"v2e: From Video Frames to Realistic DVS Events", CVPR Workshops 2021) it takes three departures
from the ideal pixel:
- each pixel's thresholds differ from C by a fixed normal mismatch (sigma_c);
- after an event a pixel is blind for a refractory time, and a change in that time is not lost:
  it fires once the pixel can, because the pixel's reference did not move;
- shot noise: events at random pixels and times, at a rate per pixel, of either polarity.

Feed it frames rendered far more often than the voxel window, so that the interpolated times
resolve the window's bins. docs/events.md lists the parameters.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from runtime.capture.event_format import EVENT_DTYPE

LOG_EPS = 0.01  # log(I + eps): a black pixel has a finite log intensity
MAX_CROSSINGS = 8  # per pixel per frame; a brighter jump is clipped rather than unbounded work


@dataclass(frozen=True)
class EventCameraModel:
    width: int = 128
    height: int = 96
    contrast: float = 0.2  # C, in log intensity, for both polarities
    sigma_c: float = 0.03  # each pixel's thresholds: normal about C with this spread, fixed per pixel
    refractory_ns: int = 1_000_000
    shot_noise_hz: float = 0.5  # noise events per pixel per second


class EventCamera:
    """Feed it rendered frames in time order; each call returns the events since the frame before."""

    def __init__(self, model: EventCameraModel = EventCameraModel(), seed: int = 0) -> None:
        self.model = model
        self._rng = np.random.default_rng(seed)
        shape = (model.height, model.width)
        floor = 0.25 * model.contrast  # a pixel with a threshold near 0 would fire on every flicker
        self._threshold = {
            sign: np.maximum(floor, self._rng.normal(model.contrast, model.sigma_c, shape)) for sign in (1, -1)
        }
        self._lower_threshold = np.minimum(self._threshold[1], self._threshold[-1]).ravel()
        self._reference = np.zeros(shape)
        self._last_event_ns = np.full(shape, np.iinfo(np.int64).min // 2, np.int64)
        self._previous: tuple[np.ndarray, int] | None = None

    def reset(self, frame: np.ndarray, t_ns: int) -> None:
        """Start again from this frame, with no events: after a jump the robot did not drive."""
        log = log_intensity(frame)
        self._reference = log.copy()
        self._previous = (log, t_ns)

    def events(self, frame: np.ndarray, t_ns: int) -> np.ndarray:
        """The events between the previous frame and this one (BGR or grey uint8), in time order."""
        if self._previous is None:
            self.reset(frame, t_ns)
            return np.zeros(0, EVENT_DTYPE)
        log = log_intensity(frame)
        before, t0 = self._previous
        self._previous = (log, t_ns)
        if t_ns <= t0:
            return np.zeros(0, EVENT_DTYPE)
        chunks = [self._crossings(before, log, t0, t_ns), self._shot_noise(t0, t_ns)]
        out = np.concatenate(chunks)
        return out[np.argsort(out["t"], kind="stable")]

    def _crossings(self, before: np.ndarray, after: np.ndarray, t0: int, t1: int) -> np.ndarray:
        # Only pixels whose change reaches their lower threshold can fire: work on those alone.
        reference, last_event = self._reference.ravel(), self._last_event_ns.ravel()
        pixels = np.flatnonzero(np.abs(after.ravel() - reference) >= self._lower_threshold)
        if not len(pixels):
            return np.zeros(0, EVENT_DTYPE)
        start, end = before.ravel()[pixels], after.ravel()[pixels]
        change = end - start
        slope = np.where(change != 0, change, np.inf)  # a pixel with no change crosses nothing
        level_now, last = reference[pixels], last_event[pixels]
        rising, falling = self._threshold[1].ravel()[pixels], self._threshold[-1].ravel()[pixels]
        live = np.ones(len(pixels), bool)  # not yet blind, and crossed every threshold so far
        found = []
        for _ in range(MAX_CROSSINGS):
            gap = end - level_now
            sign = np.sign(gap).astype(np.int8)
            threshold = np.where(sign > 0, rising, falling)
            crossing = live & (np.abs(gap) >= threshold)
            if not crossing.any():
                break
            level = level_now + sign * threshold
            fraction = np.clip((level - start) / slope, 0.0, 1.0)
            t = t0 + np.round(fraction * (t1 - t0)).astype(np.int64)
            ready = crossing & (t - last >= self.model.refractory_ns)
            live &= ready  # a blind pixel's change stays, and fires on a later frame
            fired = np.flatnonzero(ready)
            found.append(_records(t[fired], pixels[fired] % self.model.width, pixels[fired] // self.model.width,
                                  sign[fired]))  # fmt: skip
            level_now = np.where(ready, level, level_now)
            last = np.where(ready, t, last)
        reference[pixels], last_event[pixels] = level_now, last
        return np.concatenate(found) if found else np.zeros(0, EVENT_DTYPE)

    def _shot_noise(self, t0: int, t1: int) -> np.ndarray:
        m = self.model
        count = self._rng.poisson(m.shot_noise_hz * m.width * m.height * (t1 - t0) / 1e9)
        t = self._rng.integers(t0, t1, count, endpoint=True)
        x = self._rng.integers(0, m.width, count)
        y = self._rng.integers(0, m.height, count)
        return _records(t, x, y, self._rng.choice(np.array([-1, 1], np.int8), count))


def log_intensity(frame: np.ndarray) -> np.ndarray:
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    return np.log(grey.astype(np.float64) / 255.0 + LOG_EPS)


def _records(t: np.ndarray, x: np.ndarray, y: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = np.empty(len(t), EVENT_DTYPE)
    out["t"], out["x"], out["y"], out["p"] = t, x, y, p
    return out
