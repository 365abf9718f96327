"""The profile schema: frozen dataclasses the TOML is validated into. Standard library only.

Steering follows ROS REP 103: positive is counter-clockwise (a left turn), in degrees.
"""

from dataclasses import dataclass
from typing import Literal

from profiles.camera_format import CameraFormat, camera_format

Standardise = Literal["dataset", "frame", "contrast", "chroma_axes"]  # ImagePreprocess.standardise
CHROMA_STANDARDISE: tuple[Standardise, ...] = ("contrast", "chroma_axes")  # these work on YUV's chroma plane


@dataclass(frozen=True)
class ImagePreprocess:
    """Camera BGR uint8 -> [centre crop] -> resize -> colour conversion -> /255 -> [standardise by
    the frame's own statistics] -> (x - mean) / std -> zero the mask disc and what lies beyond the lens circle."""

    kind: Literal["image"]
    width: int
    height: int
    interpolation: Literal["nearest", "linear", "area", "cubic"]
    # yuv: OpenCV BGR2YUV (BT.601, full range); gray: BGR2GRAY, one channel
    color: Literal["yuv", "bgr", "rgb", "gray"]
    mask_radius_px: int  # centred disc set to 0 after normalising; 0 for none
    # Per channel, after /255, measured on the training set. A model's contract always carries its
    # own; a profile needs them only to run a model that has no contract.
    mean: tuple[float, ...] = (0.0, 0.0, 0.0)
    std: tuple[float, ...] = (1.0, 1.0, 1.0)
    # centre: cut the middle of the frame to width:height first, so the resize keeps the aspect
    # (the centre crop at inference of "Path Planning for Autonomous Mobile Robots"); none: resize the whole frame
    crop: Literal["none", "centre"] = "none"
    # frame: each channel is first standardised by its own frame's mean and std outside the mask,
    # so a site's overall colour cast, brightness and contrast do not reach the network
    # ("Uncalibrated Spherical Images": "normalized in the YUV color space to achieve zero mean and unit
    # variance"); contrast (yuv only): each pixel becomes its contrast with the frame's ground
    # outside the mask: luma less the mean luma, the distance of its chroma from the mean chroma,
    # and the distance of its luma from the mean luma, each then standardised as in frame, so which
    # way a colour points (green grass or dry) does not reach the network either; chroma_axes (yuv
    # only): as frame, with the chroma first turned onto its principal axes over the kept pixels,
    # each pointed so its skew is positive, so the ground's minority (a trail) lies on the positive
    # side of the first whichever way its colour points, and which side of the ground a colour lies
    # on, which contrast's distances drop, is kept; dataset: only the training set's mean and std
    standardise: Standardise = "dataset"
    # The centred circle a fisheye's image fills, at the network's input: beyond it (the corners of
    # the cropped square) the lens sees nothing, so those pixels are set to 0 and, like the mask
    # disc, left out of a frame's statistics; 0: the whole square is image
    lens_radius_px: int = 0

    @property
    def channels(self) -> int:
        return 1 if self.color == "gray" else 3


@dataclass(frozen=True)
class DepthPreprocess:
    """Depth in metres -> resize -> clip to [0, clip_m] -> / clip_m, so [0, 1]; a 0 (no return) stays 0."""

    kind: Literal["depth"]
    width: int
    height: int
    interpolation: Literal["nearest", "linear", "area", "cubic"]
    clip_m: float


@dataclass(frozen=True)
class VoxelPreprocess:
    """An event camera's voxel grid (bins x H x W, normalised by capture) -> resize -> (1, bins, H, W).
    A voxel grid is already the network's input; only its size changes."""

    kind: Literal["voxel"]
    width: int
    height: int
    interpolation: Literal["nearest", "linear", "area", "cubic"]
    bins: int


def speed_shares(
    classes: int, forward: tuple[float, ...], lateral: tuple[float, ...]
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Each class's forward and sideways share of the speed, with what an empty list means."""
    return tuple(forward) or (1.0,) * classes, tuple(lateral) or (0.0,) * classes


@dataclass(frozen=True)
class Steering:
    # Steering value of each class index, in degrees; index order is the network's output order.
    classes_deg: tuple[float, ...]
    # What each class does to the speed, as a share of actuation.speed_mps in -1..1: forwards,
    # and sideways to the left (a holonomic plant's). Empty: every class drives forwards at
    # speed_mps, and none sideways.
    classes_forward: tuple[float, ...] = ()
    classes_lateral: tuple[float, ...] = ()

    @property
    def speed_shares(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return speed_shares(len(self.classes_deg), self.classes_forward, self.classes_lateral)

    @property
    def class_names(self) -> tuple[str, ...]:
        """What each class does, in words, for legends: "forward", "left 30 deg", "strafe left",
        "rotate CCW". Plain ASCII, as OpenCV's fonts draw no degree sign. Derived from the class's
        steering and speed shares, so a profile of one's own is named as the bundled ones are."""
        forward, lateral = self.speed_shares
        return tuple(
            _class_name(degrees, ahead, sideways)
            for degrees, ahead, sideways in zip(self.classes_deg, forward, lateral, strict=True)
        )


def _class_name(degrees: float, forward: float, lateral: float) -> str:
    turn = "left" if degrees > 0 else "right"
    if forward == 0 and lateral == 0:
        return ("rotate CCW" if degrees > 0 else "rotate CW") if degrees else "stop"
    if forward == 0:
        motion = "strafe left" if lateral > 0 else "strafe right"
    else:
        motion = "forward" if forward > 0 else "backward"
    if degrees == 0:
        return motion
    if motion == "forward":  # the usual case reads as the turn alone
        return f"{turn} {abs(degrees):g} deg"
    return f"{motion}, {turn} {abs(degrees):g} deg"


@dataclass(frozen=True)
class Actuation:
    speed_mps: float  # speed commanded while the network drives
    max_speed_mps: float  # the host never commands more than this
    max_steer_deg: float  # the host clips steering to +-this before sending
    ttl_ms: int  # how long the controller may act on one DRIVE; <= 200 by protocol, > one period
    max_steer_rate_dps: float = 1000.0  # slew limit on the commanded steering


@dataclass(frozen=True)
class Camera:
    # A V4L2 device path or index, a video file, an image folder, a GStreamer pipeline ("gst:..."),
    # or synthetic:// (generated frames of this format, for profiling).
    uri: str = "synthetic://"
    # depth: uint16 mm or float32 m; events: an event camera (docs/events.md), whose frames are
    # voxel grids of its events, event_bins x height x width float32, one per event_window_ms
    format: Literal["bgr8", "depth16_mm", "depth32f_m", "events"] = "bgr8"
    width: int = 640
    height: int = 480
    fps: float = 30.0
    event_bins: int = 5  # "Depth Estimation in Sparse Path Networks": B = 5
    event_window_ms: float = 50.0  # "Depth Estimation in Sparse Path Networks": ΔT = 50 ms
    # realsense:// only: the camera's inter_cam_sync_mode, 0 to free-run; a D4xx external trigger
    # mode makes each frame on the trigger, at the loop's rate (docs/deploy.md, docs/latency.md).
    realsense_sync_mode: int = 0

    @property
    def frame_format(self) -> CameraFormat:
        """What format means: dtype, channels, depth unit, preprocessing, and who can carry it."""
        return camera_format(self.format)


@dataclass(frozen=True)
class ModelStage:
    """One model of a pipeline: the first is fed the frame, each later one the output before it."""

    name: str  # its latency and budget line, infer.<name>
    path: str  # relative to the profile file, or absolute
    budget_ms: float  # its share of budget.infer_ms


@dataclass(frozen=True)
class Model:
    path: str = ""  # relative to the profile file, or absolute; or the models of `stages`, in order
    stages: tuple[ModelStage, ...] = ()  # a pipeline of models, instead of `path`
    providers: tuple[str, ...] = ("TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider")
    intra_op_threads: int = 1  # one thread, no spinning: the loop owns the CPU it runs on
    intra_op_spinning: bool = False  # spinning workers burn the CPU between runs; navrun bench --compare measures it
    warmup_runs: int = 20
    trt_fp16: bool = True
    trt_engine_cache: str = "/var/cache/navrun/trt"
    # ONNX Runtime's own log, routed through navrun's at its severity; "verbose" shows how it builds a session
    log_level: Literal["verbose", "info", "warning", "error", "fatal"] = "warning"
    contract_from_profile: bool = False  # run a model without a contract using this profile's preprocess
    allow_untrained: bool = False  # drive a real port with an untrained model (sim:// always may)
    goal_image: str = ""  # the target view of a model with a goal_image input, relative to the profile


@dataclass(frozen=True)
class Filter:
    # median: temporal median over class indices, for classes ordered by steering; mode: the most
    # frequent class, for classes with no order (the goal profile's actions)
    kind: Literal["median", "mode"] = "median"
    window: int = 3  # "Uncalibrated Spherical Images": a window of 3 removes most spurious commands


@dataclass(frozen=True)
class Budget:
    """Milliseconds per stage and per tick; a tick's deadline is its release plus total_ms."""

    capture_ms: float
    preprocess_ms: float
    infer_ms: float
    filter_ms: float
    actuate_ms: float
    total_ms: float


@dataclass(frozen=True)
class Deadline:
    max_frame_age_ms: float  # no command is ever computed from an older frame
    miss_limit: int = 3  # consecutive deadline misses, or ticks without a fresh frame, before a safe stop
    recover_ticks: int = 50  # healthy ticks in FAILSAFE before re-arming
    # Automatic re-arms allowed per window; past that navrun stays stopped: a fault that keeps
    # coming back needs a person, not another try.
    max_rearms: int = 3
    rearm_window_s: float = 60.0


@dataclass(frozen=True)
class Realtime:
    sched_fifo_priority: int = 0  # 1..99 asks for SCHED_FIFO; 0 leaves the scheduler alone
    cpu_affinity: tuple[int, ...] = ()  # CPUs for the control thread; empty leaves it alone
    gc: Literal["freeze", "disable", "default"] = "freeze"  # freeze: collect once, then freeze survivors


@dataclass(frozen=True)
class Link:
    url: str = "sim://"  # pyserial URL: /dev/ttyUSB0, a pty path, loop://, socket://host:port
    baud: int = 115200
    telemetry_timeout_ms: int = 300  # link is down after this much telemetry silence
    write_timeout_ms: float = 2.0  # a write never blocks the loop longer than this
    ack_timeout_ms: int = 100  # unacknowledged commands older than this are flushed, not queued
    reconnect_min_ms: int = 50  # first reconnect backoff; doubles up to reconnect_max_ms
    reconnect_max_ms: int = 1000
    # navrun's own MAVLink ids on an autopilot (firmware_bridge.mavlink): 191 is MAV_COMP_ID_ONBOARD_COMPUTER;
    # the guard script on the vehicle knows navrun by the system id (its NAVR_SYSID).
    mavlink_system_id: int = 245
    mavlink_component_id: int = 191
    # The least a GUIDED target lives on an autopilot, whatever actuation.ttl_ms says: ArduPilot reads
    # MAVLink in its main loop (50 Hz on a rover), so targets land in 20 ms bursts, and the clock
    # estimate's round trip is 10 to 30 ms; 50 ms (spherical's) would leave one burst of slack.
    mavlink_min_ttl_ms: int = 150


@dataclass(frozen=True)
class StepperHandlebarPlant:
    """Ball-screw stepper on the handlebar of a self-balancing scooter ("Self-Balancing Steering")."""

    kind: Literal["stepper_handlebar"]
    steps_per_deg: float  # stepper steps per degree of handlebar angle through the ball screw
    max_step_rate_hz: float  # the stepper driver's top pulse rate
    travel_deg: float  # mechanical end stops at +-this
    deadband_deg: float  # no yaw within +-this handlebar angle
    linear_limit_deg: float  # yaw rate proportional to angle up to here, flattening beyond
    yaw_gain_dps_per_deg: float  # yaw rate per degree past the dead band, at nominal_speed_mps
    saturated_gain_ratio: float  # slope beyond linear_limit_deg relative to the linear slope
    nominal_speed_mps: float  # speed at which yaw_gain_dps_per_deg was measured
    max_accel_mps2: float
    brake_decel_mps2: float
    wheel_circumference_m: float
    counts_per_rev: int
    track_m: float


@dataclass(frozen=True)
class UnicyclePlant:
    """A wheeled robot that turns on the spot or while driving ("Uncalibrated Spherical Images")."""

    kind: Literal["unicycle"]
    heading_gain_per_s: float  # yaw rate setpoint = gain * commanded heading offset
    max_yaw_rate_dps: float
    max_yaw_accel_dps2: float
    max_accel_mps2: float
    brake_decel_mps2: float
    wheel_circumference_m: float
    counts_per_rev: int
    track_m: float


@dataclass(frozen=True)
class HolonomicPlant(UnicyclePlant):
    """A base that also strafes (mecanum or omni wheels, "Path Planning for Autonomous Mobile Robots"): DRIVE's
    lateral_mm_s sets its sideways speed, which follows the same acceleration and braking limits."""

    kind: Literal["holonomic"]  # type: ignore[assignment]


@dataclass(frozen=True)
class World:
    """The simulated world `--sim` drives (docs/sim.md)."""

    # spherical's trails, scooter's corridors, mazes, or the goal profile's rooms
    kind: Literal["trail", "corridor", "maze", "room"] = "trail"
    robot_radius_m: float = 0.3  # touching anything within this is a collision
    off_course_grace_s: float = 2.0  # off the trail or out of the corridor this long fails the run
    time_limit_factor: float = 2.0  # the run fails after this times the course's length at speed_mps, + 10 s
    lockstep: bool = False  # the default of --lockstep, for a world that cannot render in real time
    # Teach and repeat: every run drives the route of this seed's maze, and --sim-seed draws the
    # repeat (its start pose, look and sensor noise). None: each seed is its own maze.
    site: int | None = None
    # A room's goal (world.kind "room"): reached within this distance and heading of its pose
    goal_distance_m: float = 0.25
    goal_angle_deg: float = 15.0


@dataclass(frozen=True)
class Teleop:
    """Driving by hand (`navrun teleop`, docs/own-robot.md)."""

    # How long the operator's latest input drives after it came; 0: actuation.ttl_ms less one period,
    # so that a robot whose operator lets go or falls silent is told to stop within its TTL.
    input_timeout_ms: float = 0.0
    # Drive the class nearest the hand's steering, as the network will drive it, rather than the
    # steering itself: for a few coarse classes (the event profile's -45, 0, +45), where drives
    # steered finely teach a network that drives in classes little (docs/own-robot.md).
    steer_in_classes: bool = False
    # The gamepad's layout (runtime/teleop/gamepad.py): standard (the kernel's gamepad mapping: Xbox,
    # DualShock, DualSense, 8BitDo in X mode), sticks (a pad without analog triggers); and any of its
    # controls replaced by an evdev code name; an axis's name after "-" is read reversed.
    gamepad: Literal["standard", "sticks"] = "standard"
    steer_axis: str = ""
    throttle_axis: str = ""
    strafe_axis: str = ""
    deadman_button: str = ""
    arm_button: str = ""
    stop_button: str = ""


@dataclass(frozen=True)
class Web:
    """The page navrun serves (`--web`) and Foxglove live (`--live`)."""

    # Needed by a client on any address but localhost: navrun makes one at start when this and
    # $NAVRUN_WEB_TOKEN are empty, and prints it.
    token: str = ""
    page_fps: float = 15.0  # the most camera frames a second the page is sent


@dataclass(frozen=True)
class Profile:
    name: str
    description: str
    rate_hz: float  # control loop rate
    model: Model
    preprocess: ImagePreprocess | DepthPreprocess | VoxelPreprocess  # what the model's contract must say
    steering: Steering
    actuation: Actuation
    budget: Budget
    deadline: Deadline
    plant: StepperHandlebarPlant | UnicyclePlant | HolonomicPlant  # what the simulated controller emulates
    camera: Camera = Camera()
    filter: Filter = Filter()
    realtime: Realtime = Realtime()
    link: Link = Link()
    world: World = World()
    teleop: Teleop = Teleop()
    web: Web = Web()
    source: str = ""  # the file it was loaded from (set by the loader)

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.rate_hz)
