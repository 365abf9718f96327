#include "nav_controller.h"

#include <string.h>

#define US_PER_MS 1000

static uint32_t uptime_ms(const struct nav_controller *c, int64_t now_us)
{
    return (uint32_t)(((now_us - c->boot_us) / US_PER_MS) & 0xFFFFFFFF);
}

static void trace(struct nav_controller *c, struct nav_trace *t)
{
    if (c->hooks.trace != NULL) {
        c->hooks.trace(c->hooks.ctx, t);
    }
}

static void trace_simple(struct nav_controller *c, uint8_t kind, uint8_t seq, uint8_t reason)
{
    struct nav_trace t;

    memset(&t, 0, sizeof t);
    t.kind = kind;
    t.seq = seq;
    t.state = c->status.state;
    t.reason = reason;
    t.last_valid_us = c->status.last_valid_us;
    trace(c, &t);
}

static void emit(struct nav_controller *c, const struct nav_packet *packet)
{
    uint8_t wire[NAV_MAX_WIRE];
    struct nav_packet numbered = *packet;
    size_t len;

    numbered.seq = c->tx_seq;
    len = nav_encode_frame(&numbered, c->config.version, wire, sizeof wire);
    c->tx_seq = (uint8_t)(c->tx_seq + 1u);
    c->hooks.transmit(c->hooks.ctx, wire, len);
}

static void emit_event(struct nav_controller *c, uint8_t code, uint16_t detail, int64_t now_us)
{
    struct nav_packet p;

    memset(&p, 0, sizeof p);
    p.msg_id = NAV_MSG_EVENT;
    p.u.event.code = code;
    p.u.event.state = c->status.state;
    p.u.event.detail = detail;
    p.u.event.uptime_ms = uptime_ms(c, now_us);
    emit(c, &p);
}

static void set_target(struct nav_controller *c, int16_t steer_cdeg, int16_t speed_mm_s, int16_t lateral_mm_s)
{
    c->target.steer_cdeg = steer_cdeg;
    c->target.speed_mm_s = speed_mm_s;
    c->target.lateral_mm_s = lateral_mm_s;
    c->hooks.set_outputs(c->hooks.ctx, &c->target);
}

static void set_state(struct nav_controller *c, uint8_t state, uint8_t reason, int64_t now_us)
{
    if (state == c->status.state && reason == c->status.reason) {
        return;
    }
    c->status.state = state;
    c->status.reason = reason;
    trace_simple(c, NAV_TRACE_STATE, 0, reason);
    emit_event(c, NAV_EVENT_STATE_CHANGED, reason, now_us);
}

/* Outputs to zero first, then the state: nothing between the two can move the motors. */
static void stop(struct nav_controller *c, uint8_t reason, uint8_t state, int64_t now_us)
{
    struct nav_trace t;
    uint8_t was_driving = c->status.state == NAV_ARMED;

    set_target(c, 0, 0, 0);
    c->streaming = 0;
    if (was_driving || reason == NAV_REASON_ESTOP || reason == NAV_REASON_DISARM) {
        memset(&t, 0, sizeof t);
        t.kind = NAV_TRACE_STOP;
        t.state = c->status.state;
        t.reason = reason;
        t.was_driving = was_driving;
        t.last_valid_us = c->status.last_valid_us;
        trace(c, &t);
    }
    set_state(c, state, reason, now_us);
}

static void reject(struct nav_controller *c, uint8_t reason, uint8_t seq, int64_t now_us)
{
    c->status.commands_rejected++;
    emit_event(c, NAV_EVENT_COMMAND_REJECTED, reason, now_us);
    trace_simple(c, NAV_TRACE_REJECT, seq, reason);
}

/* Sequence numbers must advance (mod 256) by 1 to 127; the frames skipped are counted as gaps. */
static int sequence_ok(struct nav_controller *c, uint8_t seq)
{
    if (c->have_rx_seq) {
        uint8_t ahead = (uint8_t)(seq - c->rx_seq);
        if (ahead == 0 || ahead >= 128u) {
            return 0;
        }
        c->status.seq_gaps += ahead - 1u;
    }
    c->have_rx_seq = 1;
    c->rx_seq = seq;
    return 1;
}

static void arm(struct nav_controller *c, int64_t now_us)
{
    if (c->status.state == NAV_DISARMED || c->status.state == NAV_FAILSAFE) {
        c->streaming = 0;
        c->status.last_valid_us = now_us;
        c->expires_us = now_us + NAV_WATCHDOG_US;
        c->expiry_reason = NAV_REASON_WATCHDOG;
        set_state(c, NAV_ARMING, NAV_REASON_NONE, now_us);
    }
}

static int32_t magnitude(int16_t v)
{
    return v < 0 ? -(int32_t)v : (int32_t)v;
}

static int in_range(const struct nav_controller *c, const struct nav_drive *d)
{
    int32_t max_lateral = c->config.strafes ? NAV_MAX_SPEED_MM_S : 0;

    return d->ttl_ms > 0 && d->ttl_ms <= NAV_MAX_TTL_MS && magnitude(d->steer_cdeg) <= NAV_MAX_STEER_CDEG &&
           magnitude(d->speed_mm_s) <= NAV_MAX_SPEED_MM_S && magnitude(d->lateral_mm_s) <= max_lateral;
}

/* expires_ms on this clock, as a time. The u32 wraps, so it counts as at most 2^31 ms away. */
static int64_t expiry_us(const struct nav_controller *c, uint32_t expires_ms, int64_t now_us)
{
    int64_t up_ms = (now_us - c->boot_us) / US_PER_MS;
    uint32_t diff = expires_ms - (uint32_t)(up_ms & 0xFFFFFFFF);
    int64_t ahead_ms = diff < 0x80000000u ? (int64_t)diff : (int64_t)diff - 0x100000000;

    return c->boot_us + (up_ms + ahead_ms) * US_PER_MS;
}

static void drive(struct nav_controller *c, const struct nav_drive *d, uint8_t seq, int64_t now_us)
{
    struct nav_trace t;
    int64_t expiry;
    int64_t ttl_us = (int64_t)d->ttl_ms * US_PER_MS;
    int64_t lifetime_us = ttl_us < NAV_WATCHDOG_US ? ttl_us : NAV_WATCHDOG_US;

    if (!in_range(c, d)) {
        reject(c, NAV_REJECT_OUT_OF_RANGE, seq, now_us);
        return;
    }
    expiry = expiry_us(c, d->expires_ms, now_us);
    if (now_us >= expiry) {
        /* Counted without an event: on a slow link every command is late, and events would crowd
         * out the telemetry that lets the host see why. */
        c->status.late_rejected++;
        trace_simple(c, NAV_TRACE_REJECT, seq, NAV_REJECT_LATE);
        return;
    }
    if (c->status.state != NAV_ARMING && c->status.state != NAV_ARMED) {
        c->status.commands_rejected++; /* routine while disarmed, so counted without an event */
        return;
    }
    c->status.last_valid_us = now_us;
    c->expires_us = now_us + lifetime_us < expiry ? now_us + lifetime_us : expiry;
    c->expiry_reason = ttl_us >= NAV_WATCHDOG_US ? NAV_REASON_WATCHDOG : NAV_REASON_TTL_EXPIRED;
    if (c->status.state == NAV_ARMING) {
        if (!c->streaming) {
            c->streaming = 1;
            c->stream_start_us = now_us;
        }
        if (now_us - c->stream_start_us < NAV_ARM_STREAM_US) {
            return;
        }
        set_state(c, NAV_ARMED, NAV_REASON_NONE, now_us);
    }
    set_target(c, d->steer_cdeg, d->speed_mm_s, d->lateral_mm_s);
    memset(&t, 0, sizeof t);
    t.kind = NAV_TRACE_APPLY;
    t.seq = seq;
    t.state = c->status.state;
    t.drive = *d;
    t.last_valid_us = now_us;
    trace(c, &t);
}

static void handle(struct nav_controller *c, const struct nav_packet *p, int64_t now_us)
{
    if (p->msg_id == NAV_MSG_ARM) {
        c->have_rx_seq = 1;
        c->rx_seq = p->seq;
        c->rx_us = now_us;
        arm(c, now_us);
        return;
    }
    if (!sequence_ok(c, p->seq)) {
        reject(c, NAV_REJECT_STALE_SEQUENCE, p->seq, now_us);
        return;
    }
    c->rx_us = now_us;
    switch (p->msg_id) {
    case NAV_MSG_DRIVE:
        drive(c, &p->u.drive, p->seq, now_us);
        break;
    case NAV_MSG_ESTOP:
        stop(c, NAV_REASON_ESTOP, NAV_FAILSAFE, now_us);
        break;
    case NAV_MSG_DISARM:
        stop(c, NAV_REASON_DISARM, NAV_DISARMED, now_us);
        break;
    default: /* TELEMETRY and EVENT go the other way; a looped-back one is ignored */
        break;
    }
}

void nav_controller_init(struct nav_controller *c, const struct nav_config *config, const struct nav_hooks *hooks,
                         int64_t now_us)
{
    memset(c, 0, sizeof *c);
    c->config = *config;
    c->hooks = *hooks;
    nav_decoder_init(&c->decoder);
    c->status.state = NAV_DISARMED;
    c->status.reason = NAV_REASON_POWER_ON;
    c->status.last_valid_us = now_us;
    c->boot_us = now_us;
    c->rx_us = now_us;
    c->next_telemetry_us = now_us;
    c->expiry_reason = NAV_REASON_WATCHDOG;
    set_target(c, 0, 0, 0);
    trace_simple(c, NAV_TRACE_BOOT, 0, NAV_REASON_POWER_ON);
    emit_event(c, NAV_EVENT_BOOT, 0, now_us);
}

void nav_controller_receive(struct nav_controller *c, const uint8_t *bytes, size_t len, int64_t now_us)
{
    struct nav_packet packet;
    size_t i;

    for (i = 0; i < len; i++) {
        if (nav_decoder_push(&c->decoder, bytes[i], &packet)) {
            handle(c, &packet, now_us);
        }
    }
}

void nav_controller_tick(struct nav_controller *c, int64_t now_us)
{
    struct nav_measured measured;
    struct nav_packet p;
    int64_t missed;

    if ((c->status.state == NAV_ARMING || c->status.state == NAV_ARMED) && now_us >= c->expires_us) {
        stop(c, c->expiry_reason, NAV_FAILSAFE, now_us);
    }
    if (now_us < c->next_telemetry_us) {
        return;
    }
    /* An absolute schedule that skips missed slots rather than bursting to catch up. */
    missed = (now_us - c->next_telemetry_us) / NAV_TELEMETRY_PERIOD_US;
    c->next_telemetry_us += (missed + 1) * NAV_TELEMETRY_PERIOD_US;
    memset(&measured, 0, sizeof measured);
    c->hooks.read_sensors(c->hooks.ctx, &measured);
    memset(&p, 0, sizeof p);
    p.msg_id = NAV_MSG_TELEMETRY;
    nav_controller_telemetry(c, now_us, &measured, &p.u.telemetry);
    emit(c, &p);
}

void nav_controller_trip(struct nav_controller *c, int64_t now_us)
{
    if (c->status.state == NAV_ARMING || c->status.state == NAV_ARMED) {
        stop(c, NAV_REASON_DRIVER_FAULT, NAV_FAILSAFE, now_us);
    }
}

void nav_controller_telemetry(const struct nav_controller *c, int64_t now_us, const struct nav_measured *measured,
                              struct nav_telemetry *out)
{
    const struct nav_decode_stats *stats = &c->decoder.stats;
    int64_t age_ms = (now_us - c->rx_us) / US_PER_MS;

    out->state = c->status.state;
    out->reason = c->status.reason;
    out->last_seq = c->have_rx_seq ? c->rx_seq : 0;
    out->last_seq_age_ms = !c->have_rx_seq ? NAV_NO_AGE : age_ms >= NAV_NO_AGE - 1 ? NAV_NO_AGE - 1 : (uint16_t)age_ms;
    out->crc_errors = (uint16_t)(stats->crc_errors & 0xFFFFu);
    out->seq_gaps = (uint16_t)(c->status.seq_gaps & 0xFFFFu);
    out->rejected = (uint16_t)((nav_decode_stats_non_crc(stats) + c->status.commands_rejected) & 0xFFFFu);
    out->late_rejected = (uint16_t)(c->status.late_rejected & 0xFFFFu);
    out->steer_cdeg = measured->steer_cdeg;
    out->speed_mm_s = measured->speed_mm_s;
    out->enc_left = measured->enc_left;
    out->enc_right = measured->enc_right;
    out->uptime_ms = uptime_ms(c, now_us);
    out->lateral_mm_s = measured->lateral_mm_s;
}

const struct nav_status *nav_controller_status(const struct nav_controller *c)
{
    return &c->status;
}

const struct nav_decode_stats *nav_controller_decode_stats(const struct nav_controller *c)
{
    return &c->decoder.stats;
}

size_t nav_controller_size(void)
{
    return sizeof(struct nav_controller);
}
