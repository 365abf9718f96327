"""gst:PIPELINE through GStreamer's own Python bindings (PyGObject), the `gstreamer` extra.

pip's OpenCV is built without GStreamer, and building one with it takes hours; PyGObject builds
in seconds against the system's GStreamer and GObject introspection (docs/deploy.md). The
pipeline ends in an appsink (the one named `navrun`, or its only one); navrun sets it to keep
only the newest buffer, and not to wait for the pipeline clock, so a frame is handed over as
soon as it exists.

A frame's capture time is its buffer's PTS plus the pipeline's base time: on GStreamer's system
clock, which is CLOCK_MONOTONIC, the host clock the loop runs on. For a live source the PTS is
when the buffer was captured, so end-to-end latency counts what the pipeline itself took.
"""

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from profiles.camera_format import FORMATS, CameraFormat
from runtime.capture.camera import GrabberCamera
from runtime.errors import CameraError

SCHEME = "gst:"
SINK_NAME = "navrun"
PULL_TIMEOUT_S = 1.0  # a live source silent this long is a failed camera, reopened with backoff
PIXELS = {"BGR": (np.uint8, 3), "GRAY16_LE": (np.uint16, 1)}


def _gst() -> tuple[Any, Any]:
    """Gst and GstVideo, or a CameraError saying how to install them."""
    try:
        import gi

        gi.require_version("Gst", "1.0")
        gi.require_version("GstApp", "1.0")
        gi.require_version("GstVideo", "1.0")
        # GstApp, imported only to load it, is what gives an appsink its pull methods.
        from gi.repository import Gst, GstApp, GstVideo  # noqa: F401
    except (ImportError, ValueError) as exc:
        raise CameraError(
            f"gst: pipelines need GStreamer's Python bindings ({exc}): pip install 'navrun[gstreamer]', "
            "with Debian's gir1.2-gst-plugins-base-1.0 (docs/deploy.md)"
        ) from exc
    if not Gst.is_initialized():
        Gst.init(None)
    return Gst, GstVideo


def has_bindings() -> bool:
    try:
        _gst()
    except CameraError:
        return False
    return True


class GstCamera(GrabberCamera):
    live = True
    timestamps = "sensor"

    def __init__(
        self, uri: str, fmt: CameraFormat, clock: Callable[[], int] = time.monotonic_ns, loop: bool = False
    ) -> None:
        super().__init__(uri, clock, loop)
        if fmt.gstreamer is None:
            carried = ", ".join(name for name, f in FORMATS.items() if f.gstreamer)
            raise CameraError(f"{uri!r}: a GStreamer camera gives {carried} frames, not {fmt.name}")
        self._Gst, self._GstVideo = _gst()
        self._wanted = fmt.gstreamer
        self._pipeline: Any = None
        self._sink: Any = None
        self._capture_ns = 0

    def connect(self) -> None:
        Gst = self._Gst
        try:
            pipeline = Gst.parse_launch(self.name[len(SCHEME) :])
        except Exception as exc:  # GLib.Error: the pipeline does not parse, or names a missing element
            raise CameraError(f"{self.name!r}: {exc}") from exc
        sink = self._appsink(pipeline)
        sink.set_property("drop", True)
        sink.set_property("max-buffers", 1)
        sink.set_property("sync", False)
        if pipeline.set_state(Gst.State.PLAYING) == Gst.StateChangeReturn.FAILURE:
            why = self._bus_error(pipeline) or "it did not start"
            pipeline.set_state(Gst.State.NULL)
            raise CameraError(f"{self.name!r}: {why}")
        self._pipeline, self._sink = pipeline, sink

    def grab(self) -> np.ndarray | None:
        Gst = self._Gst
        sample = self._sink.try_pull_sample(round(PULL_TIMEOUT_S * Gst.SECOND))
        if sample is None:
            if self._sink.is_eos():
                self.live = False  # a stream that ends (a file, num-buffers) is a recording, not a device
                return None
            why = self._bus_error(self._pipeline)
            raise CameraError(why or f"no frame from the pipeline in {PULL_TIMEOUT_S:g} s")
        buffer = sample.get_buffer()
        info = self._GstVideo.VideoInfo.new_from_caps(sample.get_caps())
        name = info.finfo.name
        if name != self._wanted:
            raise CameraError(f"{self.name!r} delivers {name}; end the pipeline in video/x-raw,format={self._wanted}")
        dtype, channels = PIXELS[name]
        row_bytes = info.width * channels * np.dtype(dtype).itemsize
        ok, mapped = buffer.map(Gst.MapFlags.READ)
        if not ok:
            raise CameraError(f"{self.name!r}: a buffer could not be mapped")
        try:
            # Rows are padded to the stride (4-byte aligned: a 202-pixel BGR row is 608 bytes).
            rows = np.frombuffer(mapped.data, np.uint8, info.height * info.stride[0]).reshape(info.height, -1)
            pixels = rows[:, :row_bytes].copy().view(dtype)
        finally:
            buffer.unmap(mapped)
        self._capture_ns = self._stamp(buffer.pts)
        return pixels.reshape(info.height, info.width, channels) if channels > 1 else pixels

    def capture_ns(self) -> int:
        return self._capture_ns

    def disconnect(self) -> None:
        if self._pipeline is not None:
            self._pipeline.set_state(self._Gst.State.NULL)
            self._pipeline = self._sink = None

    def _appsink(self, pipeline: Any) -> Any:
        """The appsink named navrun, or the pipeline's only appsink."""
        Gst = self._Gst
        elements: list[Any] = [pipeline]
        if isinstance(pipeline, Gst.Bin):
            named = pipeline.get_by_name(SINK_NAME)
            if named is not None:
                return named
            elements = []
            pipeline.iterate_recurse().foreach(elements.append)
        sinks = [e for e in elements if e.get_factory() is not None and e.get_factory().get_name() == "appsink"]
        if len(sinks) != 1:
            raise CameraError(f"{self.name!r}: the pipeline must end in one appsink (or one named {SINK_NAME!r})")
        return sinks[0]

    def _stamp(self, pts: int) -> int:
        """Base time + PTS on a monotonic pipeline clock; the arrival time where there is none."""
        Gst = self._Gst
        clock = self._pipeline.get_clock()
        monotonic = isinstance(clock, Gst.SystemClock) and clock.props.clock_type == Gst.ClockType.MONOTONIC
        if pts == Gst.CLOCK_TIME_NONE or not monotonic:
            self.timestamps = "arrival"
            return self._clock()
        self.timestamps = "sensor"
        return int(self._pipeline.get_base_time() + pts)

    def _bus_error(self, pipeline: Any) -> str:
        """The first error the pipeline posted, as one line; '' if none."""
        message = pipeline.get_bus().pop_filtered(self._Gst.MessageType.ERROR)
        if message is None:
            return ""
        error, _ = message.parse_error()
        return " ".join(str(error.message).split())
