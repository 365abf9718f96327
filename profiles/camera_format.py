"""What each `camera.format` means, in one table: every module that must know asks here, and none
decodes the format's name itself (docs/profiles.md lists the formats)."""

from dataclasses import dataclass


@dataclass(frozen=True)
class CameraFormat:
    name: str
    dtype: str  # numpy's name for one value of a frame
    channels: int  # values per pixel; 0 for events, whose frames are camera.event_bins grids
    preprocess: str  # the preprocessing kind its frames take: image, depth or voxel
    depth_unit: str | None  # what one depth value counts, mm or m; None where the frames are no depth
    colour: bool  # BGR pixels: what image files, MJPEG and JPEG carry, and OpenCV converts to
    gstreamer: str | None  # the raw video format a GStreamer appsink delivers it as; None: it cannot
    realsense: bool  # a RealSense gives it: its z16 depth stream, in mm
    recorded_as_image: bool  # a recording keeps its frames as images on /camera (else as raw arrays)

    @property
    def events(self) -> bool:
        """Frames of events, binned into a voxel grid by capture."""
        return self.preprocess == "voxel"

    def frame_shape(self, width: int, height: int, event_bins: int) -> tuple[int, ...]:
        if self.events:
            return (event_bins, height, width)
        return (height, width, self.channels) if self.channels > 1 else (height, width)

    @property
    def layout(self) -> str:
        """The frame shape's axes, in words, for errors that quote a shape."""
        if self.events:
            return "camera.event_bins x height x width"
        return "height x width x channels" if self.channels > 1 else "height x width"


FORMATS = {
    f.name: f
    for f in (
        CameraFormat("bgr8", "uint8", 3, "image", None, True, "BGR", False, True),
        CameraFormat("depth16_mm", "uint16", 1, "depth", "mm", False, "GRAY16_LE", True, True),
        CameraFormat("depth32f_m", "float32", 1, "depth", "m", False, None, False, False),
        CameraFormat("events", "float32", 0, "voxel", None, False, None, False, False),
    )
}


def camera_format(name: str) -> CameraFormat:
    """The format of that name; raises ValueError naming the known ones."""
    try:
        return FORMATS[name]
    except KeyError:
        raise ValueError(f"camera.format {name!r}: choose one of {', '.join(FORMATS)}") from None
