"""The C firmware (firmware_bridge/firmware/nav_controller.c) behind ControllerFirmware's interface,
so the simulated controller, its plant and its fault hooks drive it unchanged.

The C code keeps time in microseconds from its boot; the nanosecond times it is given are floored
to those. What it traces goes into the same history, with the same fields, as the Python
firmware's records, so the HIL checks read both alike.
"""

import ctypes

from firmware_bridge import c_library as c
from firmware_bridge.protocol import (
    PROTOCOL_VERSION,
    ControllerState,
    DecodeStats,
    RejectReason,
    StopReason,
    Telemetry,
)
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.plants import Plant
from firmware_bridge.simulator.reference_firmware import MS, measurements

US = 1_000
TRACE_BOOT, TRACE_APPLY, TRACE_REJECT, TRACE_STOP, TRACE_STATE = 1, 2, 3, 4, 5


class DecoderView:
    """The C decoder's counters, read where the Python firmware's decoder keeps its own."""

    def __init__(self, firmware: "CFirmware") -> None:
        self._firmware = firmware

    @property
    def stats(self) -> DecodeStats:
        counted = self._firmware.lib.nav_controller_decode_stats(self._firmware.handle).contents
        return DecodeStats(**{name: getattr(counted, name) for name, _ in c.DecodeStats._fields_})


class CFirmware:
    def __init__(self, plant: Plant, history: SimHistory, boot_ns: int, version: int = PROTOCOL_VERSION) -> None:
        self.lib = c.load()
        self.plant = plant
        self.history = history
        self.version = version
        self.boot_ns = boot_ns
        self.decoder = DecoderView(self)
        self._encoder_base = plant.encoder_counts
        self._target = (0.0, 0.0, 0.0)
        self._now_ns = boot_ns
        self._last_tick_ns = boot_ns
        self._plant_at_now = True
        self._outbox = bytearray()
        # ctypes frees a callback whose Python object dies: these live as long as the firmware.
        self._hooks = c.Hooks(
            None,
            c.TRANSMIT(self._transmit),
            c.SET_OUTPUTS(self._set_outputs),
            c.READ_SENSORS(self._read_sensors),
            c.TRACE(self._trace),
        )
        self._state = ctypes.create_string_buffer(self.lib.nav_controller_size())
        self.handle = ctypes.cast(self._state, ctypes.c_void_p)
        config = c.Config(version, 1 if plant.strafes else 0)
        self.lib.nav_controller_init(self.handle, ctypes.byref(config), ctypes.byref(self._hooks), 0)

    # -- the interface of ControllerFirmware ----------------------------------------------------------
    def feed(self, data: bytes, now_ns: int) -> None:
        if data:
            buffer = (ctypes.c_uint8 * len(data)).from_buffer_copy(data)
            self.lib.nav_controller_receive(self.handle, buffer, len(data), self._us(now_ns))

    def tick(self, now_ns: int) -> bytes:
        self._plant_at_now = False
        self.lib.nav_controller_tick(self.handle, self._us(now_ns))
        self._advance_plant()
        out = bytes(self._outbox)
        self._outbox.clear()
        return out

    def trip(self, now_ns: int) -> None:
        self.lib.nav_controller_trip(self.handle, self._us(now_ns))

    def power_off(self, now_ns: int) -> None:
        """A reset cuts the outputs at once; the firmware that boots next starts with them off."""
        if self.state is ControllerState.ARMED:
            self.history.record("stop", now_ns, reason="RESET", was_driving=True, last_valid_ns=self._last_valid_ns())

    def telemetry(self, now_ns: int) -> Telemetry:
        measured = c.Measured(**measurements(self.plant, self._encoder_base))
        out = c.Telemetry()
        self.lib.nav_controller_telemetry(self.handle, self._us(now_ns), ctypes.byref(measured), ctypes.byref(out))
        return Telemetry(**{name: getattr(out, name) for name, _ in c.Telemetry._fields_})

    def uptime_ms(self, now_ns: int) -> int:
        return ((now_ns - self.boot_ns) // MS) & 0xFFFFFFFF

    @property
    def state(self) -> ControllerState:
        return ControllerState(self._status().state)

    @property
    def reason(self) -> StopReason:
        return StopReason(self._status().reason)

    @property
    def seq_gaps(self) -> int:
        return self._status().seq_gaps

    @property
    def commands_rejected(self) -> int:
        return self._status().commands_rejected

    @property
    def late_rejected(self) -> int:
        return self._status().late_rejected

    # -- the C side's hooks ---------------------------------------------------------------------------
    def _us(self, now_ns: int) -> int:
        self._now_ns = now_ns
        return (now_ns - self.boot_ns) // US

    def _status(self) -> c.Status:
        return self.lib.nav_controller_status(self.handle).contents

    def _last_valid_ns(self, last_valid_us: int | None = None) -> int:
        us = self._status().last_valid_us if last_valid_us is None else last_valid_us
        return self.boot_ns + us * US

    def _advance_plant(self) -> None:
        """Moves the plant to now under the setpoint in force, once a tick, before anything reads it."""
        if self._plant_at_now:
            return
        self._plant_at_now = True
        dt_s = max(0, self._now_ns - self._last_tick_ns) / 1e9
        self._last_tick_ns = self._now_ns
        steer, speed, lateral = self._target
        self.plant.step(steer, speed, dt_s, lateral)

    def _transmit(self, _ctx: int | None, data: "ctypes._Pointer[ctypes.c_uint8]", length: int) -> None:
        self._outbox += ctypes.string_at(data, length)

    def _set_outputs(self, _ctx: int | None, setpoint: "ctypes._Pointer[c.Setpoint]") -> None:
        s = setpoint.contents
        self._target = (s.steer_cdeg / 100.0, s.speed_mm_s / 1000.0, s.lateral_mm_s / 1000.0)

    def _read_sensors(self, _ctx: int | None, measured: "ctypes._Pointer[c.Measured]") -> None:
        self._advance_plant()
        for name, value in measurements(self.plant, self._encoder_base).items():
            setattr(measured.contents, name, value)

    def _trace(self, _ctx: int | None, trace: "ctypes._Pointer[c.Trace]") -> None:
        t, now = trace.contents, self._now_ns
        if t.kind == TRACE_BOOT:
            self.history.record("boot", self.boot_ns)
        elif t.kind == TRACE_APPLY:
            d = t.drive
            self.history.record(
                "apply",
                now,
                seq=t.seq,
                steer_cdeg=d.steer_cdeg,
                speed_mm_s=d.speed_mm_s,
                lateral_mm_s=d.lateral_mm_s,
                ttl_ms=d.ttl_ms,
            )
        elif t.kind == TRACE_REJECT:
            self.history.record("reject", now, reason=RejectReason(t.reason).name, seq=t.seq)
        elif t.kind == TRACE_STOP:
            self.history.record(
                "stop",
                now,
                reason=StopReason(t.reason).name,
                was_driving=bool(t.was_driving),
                last_valid_ns=self._last_valid_ns(t.last_valid_us),
            )
        elif t.kind == TRACE_STATE:
            self.history.record("state", now, state=ControllerState(t.state).name, reason=StopReason(t.reason).name)
