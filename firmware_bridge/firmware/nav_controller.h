/* The controller's state machine of docs/protocol.md section 7: arming, the TTL, the expiry on its
 * own clock and the 200 ms watchdog, the sequence check, the counters and the telemetry.
 *
 * Portable C99: no heap, nothing from libc beyond <stdint.h>, <stddef.h> and <string.h>. The
 * caller owns the struct, passes in the time, and is reached only through the hooks, so the same
 * code runs on a microcontroller and in navrun's hardware-in-the-loop harness.
 *
 * Times are microseconds on the controller's own monotonic clock, as int64_t. A 32-bit hardware
 * timer must be extended to 64 bits by the caller (count its overflows); it never wraps then.
 */
#ifndef NAV_CONTROLLER_H
#define NAV_CONTROLLER_H

#include <stddef.h>
#include <stdint.h>

#include "nav_protocol.h"

enum nav_state { NAV_DISARMED = 0, NAV_ARMING = 1, NAV_ARMED = 2, NAV_FAILSAFE = 3 };

/* Why the controller is not driving; NONE while ARMED. */
enum nav_stop_reason {
    NAV_REASON_NONE = 0,
    NAV_REASON_POWER_ON = 1,
    NAV_REASON_WATCHDOG = 2,
    NAV_REASON_TTL_EXPIRED = 3,
    NAV_REASON_ESTOP = 4,
    NAV_REASON_DISARM = 5,
    NAV_REASON_DRIVER_FAULT = 6
};

enum nav_event_code { NAV_EVENT_BOOT = 1, NAV_EVENT_STATE_CHANGED = 2, NAV_EVENT_COMMAND_REJECTED = 3 };

enum nav_reject_reason {
    NAV_REJECT_NOT_ARMED = 1,
    NAV_REJECT_OUT_OF_RANGE = 2,
    NAV_REJECT_STALE_SEQUENCE = 3,
    NAV_REJECT_LATE = 4
};

#define NAV_WATCHDOG_US 200000
#define NAV_ARM_STREAM_US 500000
#define NAV_TELEMETRY_PERIOD_US 20000

/* What the motors are told: zero speeds and centred steering whenever the controller stops. */
struct nav_setpoint {
    int16_t steer_cdeg;
    int16_t speed_mm_s;
    int16_t lateral_mm_s;
};

/* What the sensors measure, for TELEMETRY. Encoders count from boot and wrap. */
struct nav_measured {
    int16_t steer_cdeg;
    int16_t speed_mm_s;
    int16_t lateral_mm_s;
    int32_t enc_left;
    int32_t enc_right;
};

/* A record of what the controller did, for a test harness or a log; a firmware may ignore it. */
enum nav_trace_kind {
    NAV_TRACE_BOOT = 1,
    NAV_TRACE_APPLY = 2,  /* drive and seq: a DRIVE acted on */
    NAV_TRACE_REJECT = 3, /* reason (enum nav_reject_reason) and seq */
    NAV_TRACE_STOP = 4,   /* reason (enum nav_stop_reason), was_driving, last_valid_us */
    NAV_TRACE_STATE = 5   /* state and reason */
};

struct nav_trace {
    uint8_t kind;
    uint8_t seq;
    uint8_t state;
    uint8_t reason;
    uint8_t was_driving;
    struct nav_drive drive;
    int64_t last_valid_us; /* when the last valid DRIVE arrived */
};

/* Every hook but trace must be set. transmit and set_outputs may be called from inside
 * nav_controller_receive as well as from nav_controller_tick. */
struct nav_hooks {
    void *ctx;
    void (*transmit)(void *ctx, const uint8_t *bytes, size_t len);
    void (*set_outputs)(void *ctx, const struct nav_setpoint *setpoint);
    void (*read_sensors)(void *ctx, struct nav_measured *measured);
    void (*trace)(void *ctx, const struct nav_trace *trace);
};

struct nav_config {
    uint8_t version; /* the protocol version it sends: NAV_PROTOCOL_VERSION */
    uint8_t strafes; /* 1 for a holonomic base; otherwise a DRIVE with a sideways speed is refused */
};

/* Counters that TELEMETRY sends as wrapping u16, kept whole here. */
struct nav_status {
    uint8_t state;
    uint8_t reason;
    uint32_t seq_gaps;
    uint32_t commands_rejected;
    uint32_t late_rejected;
    int64_t last_valid_us;
};

struct nav_controller {
    struct nav_config config;
    struct nav_hooks hooks;
    struct nav_decoder decoder;
    struct nav_status status;
    struct nav_setpoint target;
    int64_t boot_us;
    int64_t rx_us;        /* when the frame rx_seq names arrived */
    int64_t expires_us;   /* the outputs stop here unless a newer valid DRIVE arrives */
    int64_t stream_start_us;
    int64_t next_telemetry_us;
    uint8_t expiry_reason; /* what a stop at expires_us is reported as */
    uint8_t streaming;     /* in ARMING: stream_start_us holds the first valid DRIVE's arrival */
    uint8_t have_rx_seq;
    uint8_t rx_seq;
    uint8_t tx_seq;
};

/* Boots: DISARMED with reason POWER_ON, outputs zero, EVENT BOOT sent; telemetry starts now. */
void nav_controller_init(struct nav_controller *c, const struct nav_config *config, const struct nav_hooks *hooks,
                         int64_t now_us);

/* Bytes from the UART, stamped with when they were read. */
void nav_controller_receive(struct nav_controller *c, const uint8_t *bytes, size_t len, int64_t now_us);

/* Call at least once a millisecond: stops the outputs when the command in force expires, and sends
 * TELEMETRY when it falls due (reading the sensors first). */
void nav_controller_tick(struct nav_controller *c, int64_t now_us);

/* The controller's own protection tripped (over-current, a driver fault, low voltage). */
void nav_controller_trip(struct nav_controller *c, int64_t now_us);

/* Its state and whole counters, and its decoder's, for a display, a log or a test. */
const struct nav_status *nav_controller_status(const struct nav_controller *c);
const struct nav_decode_stats *nav_controller_decode_stats(const struct nav_controller *c);

/* sizeof(struct nav_controller), for a binding from another language that allocates it. */
size_t nav_controller_size(void);

/* The TELEMETRY it would send at now_us with these measurements. */
void nav_controller_telemetry(const struct nav_controller *c, int64_t now_us, const struct nav_measured *measured,
                              struct nav_telemetry *out);

#endif
