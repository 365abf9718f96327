"""sim://: frames from the simulated world's process, through its shared-memory frame channel."""

from collections.abc import Callable

import numpy as np

from profiles.schema import Camera as CameraConfig
from runtime.capture.camera import Camera, Frame
from runtime.capture.frame_channel import FrameChannel
from runtime.capture.voxel import grid_before


class WorldCamera(Camera):
    """Reads the newest rendered frame; its capture time is the render time, on the shared clock.

    The run ends when the world says so (its course is over). A world that dies is a failed camera:
    the camera ends with the error, so the loop stops the robot rather than waiting for frames.
    """

    timestamps = "render"

    def __init__(self, channel: FrameChannel, world_alive: Callable[[], bool], config: CameraConfig) -> None:
        """config: the profile's camera section, which says how an event camera's events are binned."""
        self._channel = channel
        self._world_alive = world_alive
        self._last_seq = -1
        self._to_frame: Callable[[np.ndarray, int], np.ndarray] | None = None
        if config.frame_format.events:
            self._to_frame = lambda events, t: grid_before(events, config, t)

    @property
    def delivery_ns(self) -> int:
        """A frame is published its render time after the pose it shows; 0 in lockstep."""
        return self._channel.delivery_ns

    def open(self) -> None:
        self._last_seq = -1

    def read_latest(self) -> Frame | None:
        if self._channel.finished:
            self.ended = True
            self.end_reason = "the simulated course is over"
            return None
        newest = self._channel.newest(self._last_seq)
        if newest is None:
            if not self._world_alive():
                self.ended = True
                self.error = "the simulated world's process exited"
            return None
        pixels, t_capture_ns, seq = newest
        self.dropped += max(0, seq - self._last_seq - 1) if self._last_seq >= 0 else 0
        self._last_seq = seq
        if self._to_frame is not None:
            pixels = self._to_frame(pixels, t_capture_ns)
        return Frame(pixels, t_capture_ns, seq, "sim://")

    def close(self) -> None:
        """The channel belongs to the world; SimWorld closes it."""
